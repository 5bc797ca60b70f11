//! Any bytes: the covariance parser returns symmetric finite matrices or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarcal_io::covariance::parse_covariances;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(rows) = parse_covariances(Path::new("x.cov"), &text) {
        for r in rows {
            assert!(r.covariance.iter().all(|v| v.is_finite()));
            assert_eq!(r.covariance, r.covariance.transpose());
        }
    }
});
