//! Helpers shared by the GPU test files.

use skinswarm::gpu::GpuContext;

/// A GPU context, or `None` (with a loud message) when no adapter exists
/// outside CI. In CI a missing adapter is a failure (CI installs lavapipe).
pub fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var_os("CI").is_some() {
                panic!("CI is set but no GPU adapter is usable: {e}");
            }
            eprintln!("\n*** SKIPPED: no GPU adapter ({e}) ***\n");
            None
        }
    }
}
