//! Where a command writes: an output folder that is lidarcal's or empty, and files that are
//! never an input and never written over by surprise.
//!
//! A run claims its folder ([`OutputFolder::claim`]): a new or empty folder is taken; a folder
//! holding an earlier run's outputs (named in its [`MANIFEST`]) is refused unless the caller
//! forces, and then exactly that run's entries are removed first; a folder holding anything
//! else is refused. Every file is then created inside the folder (its path checked to stay
//! there) and never over an existing one, and the manifest lists each top-level entry as soon
//! as it exists, so that a run that stops half-way can still be removed by `--force`.

use crate::error::{write_error, PipelineError};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Component, Path, PathBuf};

/// The manifest's file name in an output folder.
pub const MANIFEST: &str = "lidarcal-manifest.json";

/// What an output folder's manifest says.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The version of lidarcal that wrote it.
    pub lidarcal: String,
    /// The command (`calibrate`, `snapshot`, `simulate`, `demo`).
    pub command: String,
    /// Whether the run finished (a run that stopped half-way leaves `false`).
    pub complete: bool,
    /// Every top-level entry the run made, relative to the folder (a folder's contents are
    /// the run's too).
    pub entries: Vec<Entry>,
}

/// One entry of a [`Manifest`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Its name in the output folder.
    pub path: String,
    /// `file` or `folder`.
    pub kind: EntryKind,
}

/// Whether an entry is a file or a folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EntryKind {
    /// A file.
    File,
    /// A folder (and what it holds).
    Folder,
}

/// A claimed output folder: every write goes through it.
#[derive(Debug)]
pub struct OutputFolder {
    dir: PathBuf,
    manifest: Manifest,
}

fn refuse(message: String) -> PipelineError {
    PipelineError::Output(message)
}

/// `path` made absolute with `..` and `.` resolved through the part that exists (symbolic
/// links included), the rest taken as written: what the path will name once created.
pub fn resolved(path: &Path) -> PathBuf {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(path)
    };
    let parts: Vec<Component> = absolute.components().collect();
    for k in (1..=parts.len()).rev() {
        let head: PathBuf = parts[..k].iter().collect();
        if let Ok(mut out) = head.canonicalize() {
            for part in &parts[k..] {
                match part {
                    Component::ParentDir => {
                        out.pop();
                    }
                    Component::Normal(p) => out.push(p),
                    _ => {}
                }
            }
            return out;
        }
    }
    absolute
}

/// Refuse an output `out` (flag `flag`) that is one of the `inputs`, lies inside an input
/// folder, or holds an input.
pub fn check_not_input(flag: &str, out: &Path, inputs: &[PathBuf]) -> Result<(), PipelineError> {
    let o = resolved(out);
    for input in inputs {
        let i = resolved(input);
        let why = if o == i {
            "is"
        } else if o.starts_with(&i) {
            "lies inside"
        } else if i.starts_with(&o) {
            "holds"
        } else {
            continue;
        };
        return Err(refuse(format!(
            "{flag} {}: {why} the input {}; write the outputs somewhere else",
            out.display(),
            input.display()
        )));
    }
    Ok(())
}

/// A file a scan folder's reader takes as one of its inputs (a scan or its stamps).
fn read_by_a_scan_folder(path: &Path) -> bool {
    path.file_name().is_some_and(|n| n == "timestamps.txt")
        || path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "pcd" | "ply" | "bin"))
}

/// Refuse an output file that exists, unless `force`; an output file that is an input, or
/// whose folder does not exist, always. A file inside an input folder is taken unless the
/// folder's reader would read it (a scan, `timestamps.txt`).
pub fn check_output_file(
    flag: &str,
    path: &Path,
    force: bool,
    inputs: &[PathBuf],
) -> Result<(), PipelineError> {
    let o = resolved(path);
    for input in inputs {
        let i = resolved(input);
        let inside = o.starts_with(&i) && o != i;
        if inside && !read_by_a_scan_folder(&o) {
            continue;
        }
        check_not_input(flag, path, std::slice::from_ref(input))?;
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(refuse(format!(
            "{flag} {}: the folder {} does not exist; create it first",
            path.display(),
            parent.display()
        )));
    }
    if path.is_dir() {
        return Err(refuse(format!(
            "{flag} {}: is a folder; give a file name",
            path.display()
        )));
    }
    if !force && path.symlink_metadata().is_ok() {
        return Err(refuse(format!(
            "{flag} {}: exists; lidarcal does not replace it unless --force is given",
            path.display()
        )));
    }
    Ok(())
}

/// `rel` as a path inside an output folder: plain names only (no root, `..` or `.`).
fn inside(rel: &str) -> Result<PathBuf, PipelineError> {
    let path = Path::new(rel);
    let plain = !rel.is_empty() && path.components().all(|c| matches!(c, Component::Normal(_)));
    if !plain {
        return Err(refuse(format!(
            "output '{}' would not stay inside the output folder (a bug: names are checked first)",
            rel.escape_debug()
        )));
    }
    Ok(path.to_path_buf())
}

impl OutputFolder {
    /// Claim `dir` for a run of `command` whose inputs are `inputs` (an output folder that is
    /// an input, inside one or holding one is refused). With `force`, an earlier run's entries
    /// (as its manifest names them) are removed first; nothing else ever is.
    pub fn claim(
        dir: &Path,
        command: &str,
        force: bool,
        inputs: &[PathBuf],
    ) -> Result<Self, PipelineError> {
        check_not_input("--out", dir, inputs)?;
        if dir.symlink_metadata().is_ok() && !dir.is_dir() {
            return Err(refuse(format!(
                "--out {}: is a file, not a folder",
                dir.display()
            )));
        }
        std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
        let manifest_path = dir.join(MANIFEST);
        if manifest_path.symlink_metadata().is_ok() {
            let earlier = read_manifest(&manifest_path)?;
            if !force {
                return Err(refuse(format!(
                    "--out {}: holds the outputs of an earlier `lidarcal {}` run ({} entries, listed in {MANIFEST}); choose another folder, or give --force to remove that run's files first",
                    dir.display(),
                    earlier.command,
                    earlier.entries.len()
                )));
            }
            remove_entries(dir, &earlier)?;
            std::fs::remove_file(&manifest_path).map_err(|e| write_error(&manifest_path, e))?;
        } else {
            let foreign = foreign_entries(dir)?;
            if let Some(first) = foreign.first() {
                return Err(refuse(format!(
                    "--out {}: holds {} entries lidarcal did not write ({first}{}) and no {MANIFEST}; give a new or empty folder{}",
                    dir.display(),
                    foreign.len(),
                    if foreign.len() > 1 { ", ..." } else { "" },
                    if force { " (--force removes only what an earlier run's manifest lists)" } else { "" }
                )));
            }
        }
        // The manifest is written with the first output: a run refused before it writes
        // anything leaves the folder as it found it.
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest: Manifest {
                lidarcal: env!("CARGO_PKG_VERSION").into(),
                command: command.into(),
                complete: false,
                entries: Vec::new(),
            },
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The path of a new output `rel` (relative, plain names): its folders are made and
    /// its top-level entry is recorded in the manifest; an existing file there is refused.
    pub fn file(&mut self, rel: &str) -> Result<PathBuf, PipelineError> {
        let rel_path = inside(rel)?;
        let path = self.dir.join(&rel_path);
        self.record(&rel_path, false)?;
        if path.symlink_metadata().is_ok() {
            return Err(refuse(format!(
                "{}: exists and is not this run's; lidarcal does not replace it",
                path.display()
            )));
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| write_error(parent, e))?;
        }
        Ok(path)
    }

    /// Write `bytes` as the new output `rel` (never over an existing file).
    pub fn write(&mut self, rel: &str, bytes: &[u8]) -> Result<PathBuf, PipelineError> {
        let path = self.file(rel)?;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| write_error(&path, e))?;
        f.write_all(bytes).map_err(|e| write_error(&path, e))?;
        Ok(path)
    }

    /// Make the new, empty subfolder `rel` and return its path.
    pub fn folder(&mut self, rel: &str) -> Result<PathBuf, PipelineError> {
        let rel_path = inside(rel)?;
        let path = self.dir.join(&rel_path);
        self.record(&rel_path, true)?;
        if path.symlink_metadata().is_ok() {
            return Err(refuse(format!(
                "{}: exists and is not this run's; lidarcal does not write into it",
                path.display()
            )));
        }
        std::fs::create_dir_all(&path).map_err(|e| write_error(&path, e))?;
        Ok(path)
    }

    /// Record that the run finished; returns the manifest's path.
    pub fn finish(mut self) -> Result<PathBuf, PipelineError> {
        self.manifest.complete = true;
        self.save()?;
        Ok(self.dir.join(MANIFEST))
    }

    /// Record the top-level entry of `rel` (once; the manifest is saved at once, so a run
    /// that stops leaves its entries listed), a folder when `rel` has more than one part or
    /// `is_folder`. A folder entry is new when recorded: what is under it is this run's.
    fn record(&mut self, rel: &Path, is_folder: bool) -> Result<(), PipelineError> {
        let mut parts = rel.components();
        let top = parts
            .next()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .unwrap_or_default();
        let kind = if parts.next().is_some() || is_folder {
            EntryKind::Folder
        } else {
            EntryKind::File
        };
        if self.manifest.entries.iter().any(|e| e.path == top) {
            return Ok(());
        }
        let path = self.dir.join(&top);
        if top == MANIFEST || (kind == EntryKind::Folder && path.symlink_metadata().is_ok()) {
            return Err(refuse(format!(
                "{}: exists and is not this run's; lidarcal does not write into it",
                path.display()
            )));
        }
        self.manifest.entries.push(Entry { path: top, kind });
        self.save()
    }

    fn save(&self) -> Result<(), PipelineError> {
        let path = self.dir.join(MANIFEST);
        let text = serde_json::to_string_pretty(&self.manifest).expect("plain data serialises");
        std::fs::write(&path, text + "\n").map_err(|e| write_error(&path, e))
    }
}

/// Write `bytes` as the top-level file `name` of a finished output folder `dir` (a later
/// addition to it, such as `lidarcal report DIR`'s page): the folder must be lidarcal's (its
/// manifest read), and an existing `name` is replaced only when the manifest lists it; the
/// new file is written beside and renamed over, and listed.
pub fn replace_listed(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, PipelineError> {
    let rel = inside(name)?;
    if rel.components().count() != 1 {
        return Err(refuse(format!("{name}: a report is a top-level file")));
    }
    let manifest_path = dir.join(MANIFEST);
    if manifest_path.symlink_metadata().is_err() {
        return Err(refuse(format!(
            "{}: has no {MANIFEST}, so it is no output folder of lidarcal's; lidarcal writes only into its own",
            dir.display()
        )));
    }
    let mut manifest = read_manifest(&manifest_path)?;
    let path = dir.join(&rel);
    let listed = manifest
        .entries
        .iter()
        .any(|e| e.path == name && e.kind == EntryKind::File);
    if path.symlink_metadata().is_ok() && !listed {
        return Err(refuse(format!(
            "{}: exists and is not lidarcal's (its manifest does not list it); lidarcal does not replace it",
            path.display()
        )));
    }
    let tmp = dir.join(format!(".{name}.partial"));
    std::fs::write(&tmp, bytes).map_err(|e| write_error(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| write_error(&path, e))?;
    if !listed {
        manifest.entries.push(Entry {
            path: name.into(),
            kind: EntryKind::File,
        });
        let text = serde_json::to_string_pretty(&manifest).expect("plain data serialises");
        std::fs::write(&manifest_path, text + "\n").map_err(|e| write_error(&manifest_path, e))?;
    }
    Ok(path)
}

fn read_manifest(path: &Path) -> Result<Manifest, PipelineError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        refuse(format!(
            "{}: cannot read the manifest of an earlier run ({e}); remove the folder's files by hand",
            path.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| {
        refuse(format!(
            "{}: not a lidarcal manifest ({e}); lidarcal removes nothing it cannot name; remove the folder's files by hand",
            path.display()
        ))
    })
}

/// The names in `dir` that no manifest names (all of them: there is none).
fn foreign_entries(dir: &Path) -> Result<Vec<String>, PipelineError> {
    let entries = std::fs::read_dir(dir).map_err(|e| write_error(dir, e))?;
    let mut names: Vec<String> = entries
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    Ok(names)
}

/// Remove the entries `earlier` lists (each checked to lie inside `dir`; a symbolic link is
/// removed, never followed).
fn remove_entries(dir: &Path, earlier: &Manifest) -> Result<(), PipelineError> {
    for e in &earlier.entries {
        let rel = inside(&e.path)?;
        if rel.components().count() != 1 || e.path == MANIFEST {
            return Err(refuse(format!(
                "{}: its entry '{}' is not a name in the folder; lidarcal removes nothing else",
                dir.join(MANIFEST).display(),
                e.path.escape_debug()
            )));
        }
        let path = dir.join(rel);
        let Ok(meta) = path.symlink_metadata() else {
            continue;
        };
        let removed = if meta.is_dir() && e.kind == EntryKind::Folder {
            std::fs::remove_dir_all(&path)
        } else if meta.is_dir() {
            continue;
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(|err| write_error(&path, err))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
        let mut out = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    out.push((p.clone(), std::fs::read(&p).unwrap()));
                }
            }
        }
        out.sort();
        out
    }

    #[test]
    fn a_used_folder_is_refused_and_kept_byte_for_byte() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let mut f = OutputFolder::claim(&dir, "calibrate", false, &[]).unwrap();
        f.write("a.tum", b"1 0 0 0 0 0 0 1\n").unwrap();
        f.write("sub/b.pcd", b"x").unwrap();
        f.finish().unwrap();
        let before = snapshot(&dir);
        let e = OutputFolder::claim(&dir, "snapshot", false, &[]).unwrap_err();
        assert!(e.to_string().contains("--force"), "{e}");
        assert_eq!(snapshot(&dir), before);
    }

    #[test]
    fn force_removes_that_runs_files_and_only_those() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let mut f = OutputFolder::claim(&dir, "calibrate", false, &[]).unwrap();
        f.write("a.tum", b"1").unwrap();
        f.write("sub/b.pcd", b"x").unwrap();
        // A run that stops half-way still lists what it made.
        drop(f);
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        let mut g = OutputFolder::claim(&dir, "calibrate", true, &[]).unwrap();
        assert!(!dir.join("a.tum").exists() && !dir.join("sub").exists());
        assert_eq!(
            std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
            "mine"
        );
        // ... and never replaces a file it did not write.
        assert!(g.write("notes.txt", b"theirs").is_err());
        assert_eq!(
            std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
            "mine"
        );
    }

    #[test]
    fn force_removes_a_folder_the_run_made() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let mut f = OutputFolder::claim(&dir, "simulate", false, &[]).unwrap();
        let scans = f.folder("lidar_a").unwrap();
        std::fs::write(scans.join("000000.pcd"), "x").unwrap();
        f.finish().unwrap();
        let mut g = OutputFolder::claim(&dir, "simulate", true, &[]).unwrap();
        assert!(!dir.join("lidar_a").exists());
        g.folder("lidar_a").unwrap();
    }

    #[test]
    fn a_folder_of_other_files_is_refused_even_with_force() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("scan.pcd"), "x").unwrap();
        for force in [false, true] {
            let e = OutputFolder::claim(tmp.path(), "calibrate", force, &[]).unwrap_err();
            assert!(e.to_string().contains("did not write"), "{e}");
        }
        assert_eq!(
            std::fs::read_to_string(tmp.path().join("scan.pcd")).unwrap(),
            "x"
        );
    }

    #[test]
    fn outputs_stay_inside() {
        let tmp = tempfile::tempdir().unwrap();
        let mut f = OutputFolder::claim(&tmp.path().join("o"), "calibrate", false, &[]).unwrap();
        for rel in ["../x", "/tmp/x", "a/../../x", ".", ""] {
            assert!(f.write(rel, b"x").is_err(), "{rel}");
        }
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_manifest_naming_outside_paths_removes_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("o");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(tmp.path().join("victim"), "v").unwrap();
        let m = Manifest {
            lidarcal: "0".into(),
            command: "calibrate".into(),
            complete: true,
            entries: vec![Entry {
                path: "../victim".into(),
                kind: EntryKind::File,
            }],
        };
        std::fs::write(dir.join(MANIFEST), serde_json::to_string(&m).unwrap()).unwrap();
        assert!(OutputFolder::claim(&dir, "calibrate", true, &[]).is_err());
        assert!(tmp.path().join("victim").exists());
    }

    #[test]
    fn an_output_that_is_an_input_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let scans = tmp.path().join("scans");
        std::fs::create_dir(&scans).unwrap();
        std::fs::write(scans.join("timestamps.txt"), "0\n").unwrap();
        let inputs = [scans.clone()];
        assert!(check_output_file("--out", &scans.join("timestamps.txt"), true, &inputs).is_err());
        assert!(check_output_file("--out", &scans.join("./x/../new.pcd"), true, &inputs).is_err());
        // A new trajectory beside the scans is no input.
        assert!(check_output_file("--out", &scans.join("traj.tum"), false, &inputs).is_ok());
        assert!(OutputFolder::claim(&scans.join("out"), "calibrate", false, &inputs).is_err());
        assert!(OutputFolder::claim(tmp.path(), "calibrate", false, &inputs).is_err());
        assert!(check_output_file("--out", &tmp.path().join("new.tum"), false, &inputs).is_ok());
    }
}
