//! A report opened in a real browser: Debian's `chromium`, headless (installed by
//! `bench/setup_chromium.sh`, which `.ci/run` calls). The page must load with no console
//! message (an error, a blocked request: the page's content policy reports any), make no
//! network request (the browser's own network log, the page's requests told apart from the
//! browser's background ones by their isolation key), and hold every section; a screenshot
//! is kept.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The browser: `LIDARCAL_CHROMIUM`, else `chromium` on the PATH.
fn browser() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("LIDARCAL_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n)))
        .find(|p| p.is_file())
}

/// Flags that keep the browser's own background traffic (updates, sync, safe browsing) out
/// of the way; what remains in the log with a `file://` isolation key is the page's.
const QUIET: &[&str] = &[
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--hide-scrollbars",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-breakpad",
    "--disable-client-side-phishing-detection",
    "--disable-features=Translate,OptimizationHints,MediaRouter,SpellCheck",
    "--enable-logging=stderr",
    "--v=0",
];

fn run(browser: &Path, profile: &Path, extra: &[String], page: &Path) -> (String, String) {
    let out = Command::new("timeout")
        .arg("180")
        .arg(browser)
        .args(QUIET)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("the browser runs");
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The URLs of the network log that the page itself asked for (not `file:` or `data:`).
fn page_requests(netlog: &str) -> Vec<String> {
    let log: serde_json::Value = match serde_json::from_str(netlog) {
        Ok(v) => v,
        // A log cut short by the browser's exit: the closing brackets are missing.
        Err(_) => serde_json::from_str(&format!("{}]}}", netlog.trim_end().trim_end_matches(',')))
            .unwrap_or_else(|e| panic!("the network log does not parse: {e}")),
    };
    let mut urls = Vec::new();
    for e in log["events"].as_array().into_iter().flatten() {
        let p = &e["params"];
        let (Some(url), Some(key)) = (p["url"].as_str(), p["network_isolation_key"].as_str())
        else {
            continue;
        };
        if key.contains("file://") && !url.starts_with("file:") && !url.starts_with("data:") {
            urls.push(url.to_string());
        }
    }
    urls
}

/// Open `page` in headless Chromium and check it; the screenshot goes to `screenshot`.
/// Without a browser (and without `LIDARCAL_REQUIRE_BROWSER`), says SKIPPED and returns.
pub fn check_in_browser(page: &Path, sections: &[&str], screenshot: &Path) {
    let Some(browser) = browser() else {
        assert!(
            std::env::var_os("LIDARCAL_REQUIRE_BROWSER").is_none(),
            "LIDARCAL_REQUIRE_BROWSER is set and no chromium was found (bench/setup_chromium.sh installs it)"
        );
        eprintln!("SKIPPED: the report's browser test: no chromium (bench/setup_chromium.sh installs Debian's)");
        return;
    };
    let profile = tempfile::tempdir().unwrap();
    let netlog = profile.path().join("netlog.json");
    let (_, stderr) = run(
        &browser,
        &profile.path().join("p1"),
        &[
            format!("--log-net-log={}", netlog.display()),
            format!("--screenshot={}", screenshot.display()),
            "--window-size=1280,2400".into(),
        ],
        page,
    );
    let console: Vec<&str> = stderr.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(
        console.is_empty(),
        "the report wrote to the browser's console:\n{}",
        console.join("\n")
    );
    let log = std::fs::read_to_string(&netlog).expect("the browser wrote its network log");
    let requests = page_requests(&log);
    assert!(
        requests.is_empty(),
        "the report made network requests: {requests:?}"
    );
    let shot = std::fs::read(screenshot).unwrap_or_default();
    assert!(
        shot.len() > 10_000 && &shot[1..4] == b"PNG",
        "no screenshot ({} bytes)\n{stderr}",
        shot.len()
    );
    let (dom, stderr) = run(
        &browser,
        &profile.path().join("p2"),
        &["--dump-dom".into()],
        page,
    );
    for id in sections {
        assert!(
            dom.contains(&format!("<section id=\"{id}\">")),
            "section '{id}' is missing from the rendered page\n{stderr}"
        );
    }
    let images = dom.matches("<img ").count();
    let plots = dom.matches("<svg").count();
    eprintln!(
        "browser: {} sections, {images} pictures, {plots} plots, no console message, no request; screenshot {}",
        sections.len(),
        screenshot.display()
    );
}

#[test]
fn the_page_requests_are_told_from_the_browsers_own() {
    let log = r#"{"constants":{},"events":[
        {"params":{"url":"https://accounts.google.com/x","network_isolation_key":"https://google.com https://google.com"}},
        {"params":{"url":"http://example.com/a.png","network_isolation_key":"file:// [internally: file://] file://"}},
        {"params":{"url":"data:image/png;base64,xx","network_isolation_key":"file://"}},"#;
    assert_eq!(page_requests(log), ["http://example.com/a.png"]);
}
