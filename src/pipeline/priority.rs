//! Thread priority of the pipeline's background work (Linux; elsewhere threads keep the
//! default): the calibration takes the lowest priority, so it only uses what the frame path
//! leaves. Measured: with it at the default priority, the 150 ms calibration raised the p99
//! latency of a 20 s run from 0.3 ms to as much as 5 ms.

/// Gives the calling thread the lowest priority (nice 19).
pub fn background() {
    // On Linux the nice value is per thread, and "process 0" is the calling thread.
    #[cfg(target_os = "linux")]
    let _ = rustix::process::setpriority_process(None, 19);
}
