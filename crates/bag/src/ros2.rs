//! ROS2 bags: the folder (`metadata.yaml` and its storage files) and the SQLite storage
//! (`.db3`, read with rusqlite's bundled SQLite, in insertion order, a page of rows at a time).

use crate::decode::Encoding;
use crate::error::BagError;
use crate::{sniff, Format, Message, Messages, Topic};
use rusqlite::{Connection, OpenFlags};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The storage files of a ROS2 bag folder, in order.
pub fn folder_files(dir: &Path) -> Result<Vec<(PathBuf, Format)>, BagError> {
    let meta = dir.join("metadata.yaml");
    let mut names: Vec<PathBuf> = Vec::new();
    if meta.exists() {
        let text = std::fs::read_to_string(&meta).map_err(|e| BagError::Open {
            path: meta.clone(),
            source: e,
        })?;
        let v: serde_norway::Value = serde_norway::from_str(&text)
            .map_err(|e| BagError::format(&meta, None, format!("not YAML: {e}")))?;
        let paths = v
            .get("rosbag2_bagfile_information")
            .and_then(|i| i.get("relative_file_paths"))
            .and_then(|p| p.as_sequence())
            .ok_or_else(|| {
                BagError::format(
                    &meta,
                    None,
                    "no rosbag2_bagfile_information.relative_file_paths",
                )
            })?;
        for p in paths {
            let name = p.as_str().ok_or_else(|| {
                BagError::format(&meta, None, "relative_file_paths holds a non-string")
            })?;
            // Older writers list the path with the folder's name in front.
            let direct = dir.join(name);
            let file = if direct.exists() {
                direct
            } else {
                dir.join(Path::new(name).file_name().unwrap_or_default())
            };
            if !file.exists() {
                return Err(BagError::format(
                    &meta,
                    None,
                    format!("lists {name}, which is not in the folder"),
                ));
            }
            names.push(file);
        }
    } else {
        let entries = std::fs::read_dir(dir).map_err(|e| BagError::Open {
            path: dir.to_path_buf(),
            source: e,
        })?;
        for e in entries.flatten() {
            let p = e.path();
            if matches!(
                p.extension().and_then(|x| x.to_str()),
                Some("db3") | Some("mcap")
            ) {
                names.push(p);
            }
        }
        names.sort();
    }
    if names.is_empty() {
        return Err(BagError::format(
            dir,
            None,
            "a folder with no .db3 or .mcap files: give a ROS2 bag folder or a bag file",
        ));
    }
    names
        .into_iter()
        .map(|p| sniff(&p).map(|f| (p, f)))
        .collect()
}

fn open_db(path: &Path) -> Result<Connection, BagError> {
    Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)
        .map_err(|e| BagError::format(path, None, format!("SQLite cannot open it: {e}")))
}

fn sql(path: &Path, e: rusqlite::Error) -> BagError {
    BagError::format(path, None, format!("SQLite: {e}"))
}

fn encoding_of(path: &Path, format: &str) -> Result<Encoding, BagError> {
    match format {
        "cdr" => Ok(Encoding::Cdr),
        "ros1" => Ok(Encoding::Ros1),
        other => Err(BagError::format(
            path,
            None,
            format!("serialization format '{other}' is neither 'cdr' nor 'ros1'"),
        )),
    }
}

fn topics_by_id(path: &Path, db: &Connection) -> Result<Vec<(i64, Topic)>, BagError> {
    let mut st = db
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(|e| sql(path, e))?;
    let rows = st
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
            ))
        })
        .map_err(|e| sql(path, e))?;
    let mut out = Vec::new();
    for row in rows {
        let (id, name, msg_type, format) = row.map_err(|e| sql(path, e))?;
        out.push((
            id,
            Topic {
                name,
                msg_type,
                encoding: encoding_of(path, &format)?,
            },
        ));
    }
    Ok(out)
}

/// The topics of a `.db3`.
pub fn db3_topics(path: &Path) -> Result<Vec<Topic>, BagError> {
    let db = open_db(path)?;
    Ok(topics_by_id(path, &db)?
        .into_iter()
        .map(|(_, t)| t)
        .collect())
}

/// Rows fetched per query.
const PAGE: i64 = 64;

/// Stream a `.db3`'s messages in insertion order.
pub fn db3_messages(path: &Path, filter: Option<Arc<Vec<String>>>) -> Result<Messages, BagError> {
    let db = open_db(path)?;
    let all = topics_by_id(path, &db)?;
    let topics: HashMap<i64, Arc<Topic>> = all
        .into_iter()
        .filter(|(_, t)| filter.as_ref().is_none_or(|f| f.contains(&t.name)))
        .map(|(id, t)| (id, Arc::new(t)))
        .collect();
    let ids: Vec<String> = topics.keys().map(|k| k.to_string()).collect();
    let query = format!(
        "SELECT id, topic_id, timestamp, data FROM messages WHERE id > ?1 AND topic_id IN ({}) ORDER BY id LIMIT {PAGE}",
        ids.join(",")
    );
    let path = path.to_path_buf();
    let mut last_id = i64::MIN;
    let mut page: std::collections::VecDeque<Message> = Default::default();
    let mut done = topics.is_empty();
    let mut read = 0usize;
    Ok(Box::new(std::iter::from_fn(move || {
        if let Some(m) = page.pop_front() {
            read += 1;
            return Some(Ok(m));
        }
        if done {
            return None;
        }
        let fetched = (|| -> Result<usize, rusqlite::Error> {
            let mut st = db.prepare(&query)?;
            let mut rows = st.query([last_id])?;
            let mut n = 0;
            while let Some(r) = rows.next()? {
                let id: i64 = r.get(0)?;
                let topic_id: i64 = r.get(1)?;
                let t: i64 = r.get(2)?;
                let data: Vec<u8> = r.get(3)?;
                last_id = id;
                n += 1;
                if let Some(topic) = topics.get(&topic_id) {
                    page.push_back(Message {
                        topic: topic.clone(),
                        log_time_ns: t,
                        data,
                    });
                }
            }
            Ok(n)
        })();
        match fetched {
            Ok(n) => {
                if n < PAGE as usize {
                    done = true;
                }
            }
            Err(e) => {
                done = true;
                page.clear();
                return Some(Err(BagError::format(
                    &path,
                    None,
                    format!("SQLite: {e} ({read} messages read before it; the .db3 is damaged)"),
                )));
            }
        }
        let m = page.pop_front()?;
        read += 1;
        Some(Ok(m))
    })))
}
