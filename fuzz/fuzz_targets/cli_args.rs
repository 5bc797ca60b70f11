//! The command line's parsing: any argument list (split on NUL bytes) parses or is refused
//! by clap, and a config text parses or is refused with a message, never a panic.

#![no_main]

use clap::Parser;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut args = vec!["lidarcal".to_string()];
    args.extend(text.split('\0').map(String::from));
    let _ = lidarcal::Cli::try_parse_from(&args);
    // Each piece is also a name, a recording source and a config file's text.
    for piece in text.split('\0') {
        let _ = lidarcal_core::check_name(piece);
        let _ = lidarcal_pipeline::recording::split_source(piece);
    }
    let path = std::path::Path::new("fuzz.toml");
    let _ = lidarcal_pipeline::Config::parse(path, &text);
    if let Ok(sim) = lidarcal_pipeline::simulate::SimConfig::parse(path, &text) {
        let _ = sim.validate();
    }
});
