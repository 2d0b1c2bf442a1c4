//! OpenCL plumbing shared by the stage modules: device selection, program builds
//! (with the generated constant header), raw kernel launches and per-stage timing.

use crate::error::{Error, Result};
use ocl::core::ArgVal;
use ocl::enums::{ProfilingInfo, ProfilingInfoResult};
use ocl::{Buffer, Context, Device, Event, OclPrm, Platform, Program, Queue};

/// A kernel whose arguments are set at each launch.
pub(crate) struct Kernel {
    k: ocl::core::Kernel,
    name: &'static str,
}

/// Compiler options for every program: correctly rounded `/` and `sqrt` so the kernels
/// and the CPU twin agree to the last bit wherever the arithmetic is the same
/// (`FP_CONTRACT OFF` comes from the generated header).
const BUILD_OPTIONS: &str = "-cl-fp32-correctly-rounded-divide-sqrt -cl-std=CL1.2";

/// Embedded shared kernel helpers (SH evaluation, energy policy), prepended to each stage.
const SH_CL: &str = include_str!("../kernels/sh.cl");

/// An OpenCL device with its context and one in-order, profiling queue.
pub(crate) struct Cl {
    pub context: Context,
    pub queue: Queue,
    pub device: Device,
    pub name: String,
}

impl Cl {
    /// The first OpenCL device of the first platform that has one.
    pub fn new() -> Result<Cl> {
        // The ICD loader and PoCL initialise on first use; two threads doing that at once
        // were seen to get "platform has no device". One opener at a time.
        static OPEN: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _one = OPEN.lock().unwrap_or_else(|e| e.into_inner());
        platforms_exist()?;
        let platforms = ocl::core::get_platform_ids().map_err(|e| Error::NoDevice(e.to_string()))?;
        let mut last = String::from("no OpenCL platform is installed (install pocl-opencl-icd)");
        for p in platforms.into_iter().map(Platform::new) {
            match Device::list_all(p) {
                Ok(devs) if !devs.is_empty() => return Cl::with_device(p, devs[0]),
                Ok(_) => last = format!("platform '{}' has no device", p.name().unwrap_or_default()),
                Err(e) => last = e.to_string(),
            }
        }
        Err(Error::NoDevice(last))
    }

    /// Whether the device is a CPU (`CL_DEVICE_TYPE_CPU`, e.g. PoCL).
    pub fn is_cpu(&self) -> bool {
        matches!(self.device.info(ocl::enums::DeviceInfo::Type), Ok(ocl::enums::DeviceInfoResult::Type(t)) if t.contains(ocl::flags::DEVICE_TYPE_CPU))
    }

    /// Whether the device reports the extension `name`.
    pub fn has_extension(&self, name: &str) -> bool {
        matches!(self.device.info(ocl::enums::DeviceInfo::Extensions), Ok(ocl::enums::DeviceInfoResult::Extensions(e)) if e.split_whitespace().any(|x| x == name))
    }

    fn with_device(platform: Platform, device: Device) -> Result<Cl> {
        let name = device.name().map_err(|e| Error::cl("querying the device name", e))?;
        let context = Context::builder()
            .platform(platform)
            .devices(device)
            .build()
            .map_err(|e| Error::cl("creating the context", e))?;
        let queue = Queue::new(&context, device, Some(ocl::flags::QUEUE_PROFILING_ENABLE))
            .map_err(|e| Error::cl("creating the queue", e))?;
        Ok(Cl { context, queue, device, name })
    }

    /// Builds `kernels/<stem>.cl` (given as `src`) behind the generated header.
    pub fn program(&self, stem: &str, src: &str) -> Result<Program> {
        let full = format!("{}\n{}\n{}", crate::sh::cl_header(), SH_CL, src);
        Program::builder()
            .src(full)
            .devices(self.device)
            .cmplr_opt(BUILD_OPTIONS)
            .build(&self.context)
            .map_err(|e| Error::KernelBuild { kernel: stem.into(), log: e.to_string() })
    }

    /// One kernel of a built program.
    pub fn kernel(&self, program: &Program, name: &'static str) -> Result<Kernel> {
        let k = ocl::core::create_kernel(program.as_core(), name)
            .map_err(|e| Error::cl(format!("creating kernel {name}"), e))?;
        Ok(Kernel { k, name })
    }

    /// A device buffer of `len` elements (at least 1), zero-filled.
    pub fn buffer<T: OclPrm>(&self, len: usize) -> Result<Buffer<T>> {
        Buffer::<T>::builder()
            .queue(self.queue.clone())
            .len(len.max(1))
            .fill_val(T::default())
            .build()
            .map_err(|e| Error::cl(format!("allocating a buffer of {len} elements"), e))
    }

    /// Copies `data` into the front of `buf` (blocking).
    pub fn upload<T: OclPrm>(&self, buf: &Buffer<T>, data: &[T]) -> Result<()> {
        if data.is_empty() {
            return Ok(());
        }
        buf.write(data).len(data.len()).enq().map_err(|e| Error::cl("uploading", e))
    }

    /// Reads the first `len` elements of `buf` by mapping it (zero-copy on CPU devices).
    pub fn download<T: OclPrm>(&self, buf: &Buffer<T>, len: usize) -> Result<Vec<T>> {
        if len == 0 {
            return Ok(Vec::new());
        }
        // SAFETY: the queue is in order and the map is read-only; the mapped slice is
        // copied out before the map is released.
        unsafe {
            let mut map = buf.map().read().len(len).enq().map_err(|e| Error::cl("mapping for read", e))?;
            let v = map.to_vec();
            map.unmap().enq().map_err(|e| Error::cl("unmapping", e))?;
            Ok(v)
        }
    }

    /// Zero-fills `buf` (enqueued, not waited on).
    pub fn zero<T: OclPrm>(&self, buf: &Buffer<T>) -> Result<()> {
        buf.cmd().fill(T::default(), None).enq().map_err(|e| Error::cl("clearing a buffer", e))
    }

    /// Waits for everything enqueued.
    pub fn finish(&self) -> Result<()> {
        self.queue.finish().map_err(|e| Error::cl("waiting for the queue", e))
    }
}

/// [`Error::NoDevice`] at once when the ICD loader reports no platform. ocl's platform
/// listing retries `CL_PLATFORM_NOT_FOUND_KHR` for 10 s (and `Platform::list` then
/// panics): measured, falling back to the CPU twin took 10.2 s with no platform installed.
/// This asks `clGetPlatformIDs` for the count directly, 5 times 100 ms apart.
fn platforms_exist() -> Result<()> {
    use ocl::core::ffi::{clGetPlatformIDs, cl_uint, CL_PLATFORM_NOT_FOUND_KHR, CL_SUCCESS};
    for attempt in 0..5 {
        let mut n: cl_uint = 0;
        // SAFETY: the count-only form of clGetPlatformIDs: no output array, one valid out-pointer.
        let err = unsafe { clGetPlatformIDs(0, std::ptr::null_mut(), &mut n) };
        if (err == CL_SUCCESS && n > 0) || (err != CL_SUCCESS && err != CL_PLATFORM_NOT_FOUND_KHR) {
            return Ok(()); // platforms, or another failure the full listing will report
        }
        if attempt < 4 {
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
    Err(Error::NoDevice("the OpenCL ICD loader found no platform".into()))
}

/// One kernel argument.
pub(crate) enum Arg<'a> {
    F(&'a Buffer<f32>),
    U(&'a Buffer<u32>),
    I(&'a Buffer<i32>),
    /// `__local uint` array of this many elements.
    LocalU32(usize),
    L(&'a Buffer<u64>),
    U32(u32),
    I32(i32),
    F32(f32),
}

/// Kernel events per pipeline stage, turned into milliseconds after the queue finishes.
#[derive(Default)]
pub(crate) struct StageEvents {
    events: Vec<(&'static str, &'static str, Event)>,
}

impl StageEvents {
    /// Sums device time per stage (ms), stages in first-seen order.
    pub fn millis(&self) -> Result<Vec<(String, f64)>> {
        self.sum_by(|stage, _| stage)
    }

    /// Sums device time per kernel (ms), kernels in first-seen order.
    pub fn millis_by_kernel(&self) -> Result<Vec<(String, f64)>> {
        self.sum_by(|_, kernel| kernel)
    }

    fn sum_by(&self, key: impl Fn(&'static str, &'static str) -> &'static str) -> Result<Vec<(String, f64)>> {
        let mut out: Vec<(String, f64)> = Vec::new();
        for (stage, kernel, ev) in &self.events {
            let stage = key(stage, kernel);
            let t = |i| match ev.profiling_info(i) {
                Ok(ProfilingInfoResult::Start(t)) | Ok(ProfilingInfoResult::End(t)) => Ok(t),
                Ok(other) => Err(Error::cl("reading profiling info", format!("{other:?}"))),
                Err(e) => Err(Error::cl("reading profiling info", e)),
            };
            let ms = (t(ProfilingInfo::End)?.saturating_sub(t(ProfilingInfo::Start)?)) as f64 * 1e-6;
            match out.iter_mut().find(|(s, _)| s == stage) {
                Some((_, acc)) => *acc += ms,
                None => out.push((stage.to_string(), ms)),
            }
        }
        Ok(out)
    }
}

/// Enqueues `kernel` over `global` (1–3 dims) with optional `local` size, recording its
/// event under `stage`.
pub(crate) fn launch(
    cl: &Cl,
    kernel: &Kernel,
    global: &[usize],
    local: Option<&[usize]>,
    args: &[Arg],
    stage: &'static str,
    events: &mut StageEvents,
) -> Result<()> {
    let (k, name) = (&kernel.k, kernel.name);
    for (i, a) in args.iter().enumerate() {
        let i = i as u32;
        let r = match a {
            Arg::F(b) => ocl::core::set_kernel_arg(k, i, ArgVal::mem(b.as_core())),
            Arg::U(b) => ocl::core::set_kernel_arg(k, i, ArgVal::mem(b.as_core())),
            Arg::I(b) => ocl::core::set_kernel_arg(k, i, ArgVal::mem(b.as_core())),
            Arg::LocalU32(n) => ocl::core::set_kernel_arg(k, i, ArgVal::local::<u32>(n)),
            Arg::L(b) => ocl::core::set_kernel_arg(k, i, ArgVal::mem(b.as_core())),
            Arg::U32(v) => ocl::core::set_kernel_arg(k, i, ArgVal::scalar(v)),
            Arg::I32(v) => ocl::core::set_kernel_arg(k, i, ArgVal::scalar(v)),
            Arg::F32(v) => ocl::core::set_kernel_arg(k, i, ArgVal::scalar(v)),
        };
        r.map_err(|e| Error::cl(format!("setting argument {i} of {name}"), e))?;
    }
    let dims = global.len() as u32;
    let mut g = [1usize; 3];
    g[..global.len()].copy_from_slice(global);
    let l = local.map(|l| {
        let mut a = [1usize; 3];
        a[..l.len()].copy_from_slice(l);
        a
    });
    let mut ev = Event::empty();
    // SAFETY: every argument was set above with the type the kernel declares; sizes are
    // checked by the stage modules that own the buffers.
    unsafe {
        ocl::core::enqueue_kernel(cl.queue.as_core(), k, dims, None, &g, l, None::<Event>, Some(&mut ev))
            .map_err(|e| Error::cl(format!("enqueueing {name} over {global:?}"), e))?;
    }
    events.events.push((stage, name, ev));
    Ok(())
}

/// The largest divisor of `n` that is at most `max`: a local size PoCL accepts (it has no
/// non-uniform work-groups) that keeps work-groups small. Left to itself PoCL may pick
/// thousands of work-items per group, whose private arrays then overflow its thread stack.
pub(crate) fn local_size(n: usize, max: usize) -> usize {
    (1..=max.min(n).max(1)).rev().find(|d| n % d == 0).unwrap_or(1)
}
