//! The binary's one `tracing` subscriber: human-readable logs on stderr at `--log-level` (or
//! `RUST_LOG`), an optional JSON log file (`--log-json`), and progress events
//! ([`jobkit::progress`]) drawn as indicatif bars on a terminal or written as a line every 10 %
//! elsewhere.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::Path;
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::filter::{filter_fn, EnvFilter, LevelFilter};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// Installs the subscriber. `level` is used when `RUST_LOG` is not set; `lines` writes
/// progress as lines even on a terminal.
pub fn init(level: &str, json: Option<&Path>, lines: bool) -> anyhow::Result<()> {
    let filter = match std::env::var("RUST_LOG") {
        Ok(spec) if !spec.is_empty() => EnvFilter::try_new(&spec)
            .map_err(|e| anyhow::anyhow!("RUST_LOG {spec:?} is not a valid filter: {e}"))?,
        _ => EnvFilter::try_new(format!("{level},progress=info")).map_err(|e| {
            anyhow::anyhow!("--log-level {level:?}: expected error, warn, info, debug or trace ({e})")
        })?,
    };
    let not_progress = filter_fn(|m| m.target() != jobkit::progress::TARGET);
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .without_time()
        .with_filter(not_progress)
        .with_filter(filter);
    let json_layer = match json {
        Some(path) => {
            let file = std::fs::File::create(path)
                .map_err(|e| anyhow::anyhow!("--log-json {}: {e}", path.display()))?;
            Some(
                tracing_subscriber::fmt::layer()
                    .json()
                    .with_writer(Mutex::new(JsonLog(file)))
                    .with_filter(LevelFilter::DEBUG),
            )
        }
        None => None,
    };
    // Each layer filters for itself: stderr by --log-level, the JSON file at debug whatever
    // --log-level says, progress events always reach the progress layer.
    let progress = ProgressLayer { bars_on_terminal: !lines, ..ProgressLayer::default() }
        .with_filter(filter_fn(|m| m.target() == jobkit::progress::TARGET));
    tracing_subscriber::registry()
        .with(fmt)
        .with(json_layer)
        .with(progress)
        .try_init()
        .map_err(|e| anyhow::anyhow!("installing the log subscriber: {e}"))
}

/// The first error writing the `--log-json` file met (tracing drops a writer's errors).
static JSON_LOG_ERROR: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// The `--log-json` file, remembering its first write error.
struct JsonLog(std::fs::File);

impl std::io::Write for JsonLog {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf).inspect_err(|e| {
            let _ = JSON_LOG_ERROR.set(e.to_string());
        })
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush().inspect_err(|e| {
            let _ = JSON_LOG_ERROR.set(e.to_string());
        })
    }
}

/// Why the `--log-json` file is incomplete, when a write to it failed.
pub fn json_log_error() -> Option<&'static str> {
    JSON_LOG_ERROR.get().map(String::as_str)
}

/// The fields of a progress event.
#[derive(Default)]
struct ProgressFields {
    what: String,
    status: String,
    done: u64,
    total: u64,
    rate: f64,
}

impl Visit for ProgressFields {
    fn record_u64(&mut self, field: &Field, value: u64) {
        match field.name() {
            "done" => self.done = value,
            "total" => self.total = value,
            _ => {}
        }
    }
    fn record_f64(&mut self, field: &Field, value: f64) {
        if field.name() == "rate" {
            self.rate = value;
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        match field.name() {
            "what" => self.what = value.to_string(),
            "status" => self.status = value.to_string(),
            _ => {}
        }
    }
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        match field.name() {
            "what" => self.what = format!("{value:?}").trim_matches('"').to_string(),
            "status" => self.status = format!("{value:?}").trim_matches('"').to_string(),
            _ => {}
        }
    }
}

/// Bars on a terminal, a line every 10 % elsewhere.
#[derive(Default)]
struct ProgressLayer {
    bars_on_terminal: bool,
    bars: Mutex<HashMap<String, ProgressBar>>,
    next_line: Mutex<HashMap<String, u64>>,
}

impl<S: Subscriber> Layer<S> for ProgressLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        if event.metadata().target() != jobkit::progress::TARGET {
            return;
        }
        let mut f = ProgressFields::default();
        event.record(&mut f);
        if self.bars_on_terminal && std::io::stderr().is_terminal() {
            let mut bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
            let bar = bars.entry(f.what.clone()).or_insert_with(|| new_bar(f.total));
            bar.set_position(f.done);
            bar.set_message(format!("{} {}", f.what, f.status));
            if f.done >= f.total {
                bar.finish_and_clear();
                bars.remove(&f.what);
            }
        } else {
            let mut next = self.next_line.lock().unwrap_or_else(|e| e.into_inner());
            let due = next.entry(f.what.clone()).or_insert(0);
            if f.done == 0 {
                *due = (f.total / 10).max(1);
            } else if f.done >= *due || f.done >= f.total {
                eprintln!("{}/{} {} ({}) {}", f.done, f.total, f.what, rate_text(f.rate), f.status);
                *due = f.done + (f.total / 10).max(1);
            }
        }
    }
}

/// `12/s` for fast work, `4.2 s each` for slow (a rate below one per second would print 0/s).
fn rate_text(rate: f64) -> String {
    if rate >= 1.0 || rate <= 0.0 {
        format!("{rate:.0}/s")
    } else {
        format!("{:.1} s each", 1.0 / rate)
    }
}

fn new_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} [{elapsed_precise}, eta {eta}]")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}
