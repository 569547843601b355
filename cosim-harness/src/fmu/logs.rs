//! Capturing the FMUs' log messages.
//!
//! The `fmi` crate hands every FMU logger call to the `log` crate (target:
//! the instance name, module path `"logger"`). [`install`] makes a
//! capturing backend the process's logger, so that when an FMU fails, the
//! harness can report what the FMU said. The buffer keeps the last
//! [`CAPACITY`] messages, so a chatty FMU cannot grow memory on a long run.
//!
//! The `fmi` crate maps an FMU's status to a log level: fmi2OK → Info,
//! fmi2Warning → Warn, fmi2Discard → Trace, fmi2Error and fmi2Fatal → Error.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

/// How many messages are kept.
pub const CAPACITY: usize = 10_000;

/// One message of an FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct FmuMessage {
    /// Position in the process-wide sequence of messages.
    pub seq: u64,
    /// The instance name the FMU passed to its logger.
    pub instance: String,
    /// Level, from the FMU's status (see the module docs).
    pub level: log::Level,
    /// The message text.
    pub message: String,
}

struct Capture {
    buffer: Mutex<VecDeque<FmuMessage>>,
    seq: AtomicU64,
    /// 0: echo nothing; else echo messages at or above this level
    /// (1 = Error … 5 = Trace) to stderr.
    echo: AtomicUsize,
}

static CAPTURE: Capture = Capture {
    buffer: Mutex::new(VecDeque::new()),
    seq: AtomicU64::new(0),
    echo: AtomicUsize::new(0),
};
static INSTALLED: OnceLock<bool> = OnceLock::new();
static WARNED: AtomicBool = AtomicBool::new(false);

impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }

    fn log(&self, record: &log::Record) {
        // Only the FMU logger callback of the `fmi` crate; its own traces
        // are not kept.
        if record.module_path() != Some("logger") {
            return;
        }
        let seq = self.seq.fetch_add(1, Ordering::SeqCst) + 1;
        let msg = FmuMessage {
            seq,
            instance: record.target().to_owned(),
            level: record.level(),
            message: record.args().to_string(),
        };
        let echo = self.echo.load(Ordering::Relaxed);
        if echo != 0 && (msg.level as usize) <= echo {
            eprintln!("[{} {}] {}", msg.instance, msg.level, msg.message);
        }
        let mut buf = self.buffer.lock().unwrap_or_else(|e| e.into_inner());
        if buf.len() == CAPACITY {
            buf.pop_front();
        }
        buf.push_back(msg);
    }

    fn flush(&self) {}
}

/// Installs the capturing backend as the `log` logger, once. Returns false
/// if another logger was installed first (then nothing is captured).
pub fn install() -> bool {
    *INSTALLED.get_or_init(|| {
        let ok = log::set_logger(&CAPTURE).is_ok();
        if ok {
            log::set_max_level(log::LevelFilter::Trace);
        }
        ok
    })
}

/// Echo FMU messages at or above `level` to stderr (`None`: echo nothing).
pub fn set_echo(level: Option<log::Level>) {
    CAPTURE.echo.store(level.map_or(0, |l| l as usize), Ordering::Relaxed);
}

/// The sequence number of the latest message; pass it to
/// [`messages_since`] to get what came after.
pub fn mark() -> u64 {
    CAPTURE.seq.load(Ordering::SeqCst)
}

/// The messages of `instance` after `mark`, oldest first.
pub fn messages_since(instance: &str, mark: u64) -> Vec<FmuMessage> {
    let buf = CAPTURE.buffer.lock().unwrap_or_else(|e| e.into_inner());
    buf.iter()
        .filter(|m| m.seq > mark && m.instance == instance)
        .cloned()
        .collect()
}

/// The messages of `instance` after `mark` as one line, for error reports:
/// "the FMU logged: …", or a note that it logged nothing.
pub fn summary_since(instance: &str, mark: u64) -> String {
    if !install() {
        if !WARNED.swap(true, Ordering::Relaxed) {
            eprintln!("cosim-harness: another `log` backend is installed; FMU messages are not captured");
        }
        return "FMU messages are not captured: another log backend is installed".to_owned();
    }
    let msgs = messages_since(instance, mark);
    if msgs.is_empty() {
        "the FMU logged no message".to_owned()
    } else {
        let text: Vec<_> = msgs.iter().map(|m| m.message.trim().to_owned()).collect();
        format!("the FMU logged: {}", text.join(" | "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn captures_only_fmu_logger_records_per_instance() {
        assert!(install());
        let m = mark();
        let rec = |target: &str, module: Option<&'static str>, text: &str| {
            log::logger().log(
                &log::Record::builder()
                    .args(format_args!("{text}"))
                    .level(log::Level::Error)
                    .target(target)
                    .module_path(module)
                    .build(),
            )
        };
        rec("unit-a", Some("logger"), "first");
        rec("unit-b", Some("logger"), "other instance");
        rec("unit-a", Some("fmi::fmi2"), "crate trace, not kept");
        rec("unit-a", Some("logger"), "second");
        let got: Vec<_> = messages_since("unit-a", m).into_iter().map(|m| m.message).collect();
        assert_eq!(got, ["first", "second"]);
        assert_eq!(summary_since("unit-a", m), "the FMU logged: first | second");
        assert_eq!(summary_since("unit-c", m), "the FMU logged no message");
    }
}
