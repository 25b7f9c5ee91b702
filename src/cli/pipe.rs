//! Output into a closed pipe (`bipmirror inspect FILE | head`): the command stops quietly with
//! the status the shell gives a process that SIGPIPE ended (141), as Unix tools do, instead of
//! panicking ("failed printing to stdout: Broken pipe") or reporting an error. Rust ignores
//! SIGPIPE, so a write into the closed pipe fails: `println!` panics, which
//! [`quiet_on_broken_pipe`] turns into that exit, and `writeln!` returns the error, which `main`
//! recognises with [`is_closed_stdout`]. No command has to care.

use std::error::Error;
use std::io::ErrorKind;

/// Exit status of a process that SIGPIPE ended (128 + 13), as the shell reports it.
pub const BROKEN_PIPE_STATUS: u8 = 141;

/// Makes a `print!`/`println!` into a closed pipe end the process quietly with
/// [`BROKEN_PIPE_STATUS`]; every other panic is reported as before.
pub fn quiet_on_broken_pipe() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied());
        if message.is_some_and(is_broken_pipe_panic) {
            std::process::exit(BROKEN_PIPE_STATUS.into());
        }
        report(info);
    }));
}

/// Whether `message` is the panic of `print!` on a closed stdout pipe: the standard library's
/// "failed printing to stdout: <error> (os error N)" with N the platform's `EPIPE` (matched by
/// its code, not its locale-dependent text).
fn is_broken_pipe_panic(message: &str) -> bool {
    message
        .strip_prefix("failed printing to stdout: ")
        .and_then(|rest| rest.rsplit_once("(os error "))
        .and_then(|(_, code)| code.strip_suffix(')')?.parse::<i32>().ok())
        .is_some_and(|code| std::io::Error::from_raw_os_error(code).kind() == ErrorKind::BrokenPipe)
}

/// Whether a command failed because it wrote into a closed stdout pipe: a broken-pipe I/O error
/// in the chain of `e`, and stdout's reader gone (so a broken socket of `emulate` still reports).
pub fn is_closed_stdout(e: &(dyn Error + 'static)) -> bool {
    let mut cause = Some(e);
    while let Some(c) = cause {
        if c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == ErrorKind::BrokenPipe)
        {
            return stdout_reader_gone();
        }
        cause = c.source();
    }
    false
}

/// Whether stdout's reading end is closed: one more newline written to it fails with a broken
/// pipe (a zero-length write would succeed either way). Asked only after a command failed with
/// a broken pipe; when stdout is fine the newline ends its output.
fn stdout_reader_gone() -> bool {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_all(b"\n")
        .and_then(|()| out.flush())
        .is_err_and(|e| e.kind() == ErrorKind::BrokenPipe)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_stdout_broken_pipe_panics_are_quiet() {
        let epipe = std::io::Error::from(ErrorKind::BrokenPipe);
        let os_epipe = (1..200)
            .map(std::io::Error::from_raw_os_error)
            .find(|e| e.kind() == ErrorKind::BrokenPipe)
            .expect("the platform has EPIPE");
        assert!(is_broken_pipe_panic(&format!(
            "failed printing to stdout: {os_epipe}"
        )));
        assert!(!is_broken_pipe_panic(&format!(
            "failed printing to stderr: {os_epipe}"
        )));
        let enospc = std::io::Error::from_raw_os_error(28);
        assert!(!is_broken_pipe_panic(&format!(
            "failed printing to stdout: {enospc}"
        )));
        assert!(!is_broken_pipe_panic(&format!(
            "failed printing to stdout: {epipe}"
        )));
        assert!(!is_broken_pipe_panic("index out of bounds"));
    }
}
