//! `lidarcal info BAG`: a recording's topics, types, message counts, rates and time range,
//! and which topics lidarcal can use.

use anyhow::Result;
use clap::Args;
use lidarcal_pipeline::bag::{info, Bag, Format};
use std::path::PathBuf;

/// Arguments of `lidarcal info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// A ROS1 bag (.bag), an MCAP (.mcap), a ROS2 .db3, or a ROS2 bag folder.
    pub bag: PathBuf,
    /// Also decode every message of this topic of point clouds as the odometry would, and
    /// say how many points it gave and how fast.
    #[arg(long, value_name = "TOPIC")]
    pub decode: Option<String>,
}

fn format_name(f: Format) -> &'static str {
    match f {
        Format::Ros1 => "ROS1 bag v2.0",
        Format::Mcap => "MCAP",
        Format::Db3 => "ROS2 SQLite (.db3)",
    }
}

/// Decode every message of `topic` to points: messages, points, NaN points, bytes, seconds.
fn decode(bag: &Bag, topic: &str) -> Result<()> {
    let t = bag.require_topic(topic)?;
    let start = std::time::Instant::now();
    let stats = lidarcal_pipeline::recording::decode_all(bag, &t)?;
    let s = start.elapsed().as_secs_f64();
    println!(
        "decoded:   {topic}: {} messages, {} points ({} non-finite dropped), {:.1} MB in {:.3} s ({:.0} MB/s)",
        stats.messages,
        stats.points,
        stats.non_finite,
        stats.bytes as f64 / 1e6,
        s,
        stats.bytes as f64 / 1e6 / s.max(1e-9)
    );
    if let Some(e) = stats.damage {
        eprintln!("warning: {e}");
    }
    Ok(())
}

/// Run the command.
pub fn run(args: &InfoArgs) -> Result<()> {
    let bag = Bag::open(&args.bag)?;
    if let Some(topic) = &args.decode {
        return decode(&bag, topic);
    }
    let facts = info(&bag)?;
    for note in bag.notes() {
        eprintln!("warning: {note}");
    }
    println!("path:      {}", args.bag.display());
    for (file, format) in bag.files() {
        if bag.files().len() > 1 || file != &args.bag {
            println!("file:      {} ({})", file.display(), format_name(*format));
        } else {
            println!("format:    {}", format_name(*format));
        }
    }
    if let Some((a, b)) = facts.span_ns {
        println!(
            "time:      {:.3} s to {:.3} s ({:.3} s)",
            a as f64 * 1e-9,
            b as f64 * 1e-9,
            (b - a) as f64 * 1e-9
        );
    }
    let total: usize = facts.topics.iter().map(|t| t.count).sum();
    println!("messages:  {total}");
    println!("topics:");
    let w = facts.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    let wt = facts
        .topics
        .iter()
        .map(|t| t.msg_type.len())
        .max()
        .unwrap_or(0);
    for t in &facts.topics {
        let rate = t
            .rate_hz()
            .map(|r| format!("{r:8.2} Hz"))
            .unwrap_or_else(|| "        - ".into());
        println!(
            "  {:w$}  {:wt$}  {:>7} msgs {}  {}",
            t.name,
            t.msg_type,
            t.count,
            rate,
            t.usable_as.map(|u| format!("use: {u}")).unwrap_or_default(),
        );
    }
    if let Some(d) = &facts.damage {
        eprintln!("warning: {d}; the counts above are of the messages before it");
    }
    Ok(())
}
