//! Probes for an OpenCL platform (build/opencl_probe.rs) so that tests needing a device are
//! reported as ignored without one.

include!("../../build/opencl_probe.rs");

fn main() {
    probe_opencl();
}
