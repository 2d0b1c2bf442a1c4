//! OpenCL plumbing shared by the stage modules: device selection, program builds
//! (with the generated constant header), raw kernel launches and per-stage timing.

use crate::error::{Error, Result};
use ocl::core::ArgVal;
use ocl::enums::{ProfilingInfo, ProfilingInfoResult};
use ocl::{Buffer, Context, Device, Event, OclPrm, Platform, Program, Queue};

/// A kernel and the parameter list its arguments struct declares ([`KernelArgs`]), checked
/// against the kernel's own when it was created ([`Cl::kernel`]).
pub(crate) struct Kernel {
    k: ocl::core::Kernel,
    name: &'static str,
    params: &'static [Param],
}

/// One kernel parameter as an arguments struct declares it: its name in the kernel source
/// and the OpenCL C type names (`clGetKernelArgInfo`'s) the Rust field type may be passed as.
pub(crate) type Param = (&'static str, &'static [&'static str]);

/// The arguments of a kernel: a struct with one field per kernel parameter, named and
/// ordered as in the kernel source ([`kernel_args!`]).
pub(crate) trait KernelArgs {
    /// Every parameter, in order.
    const PARAMS: &'static [Param];
    /// Sets every argument of `k`; the error names the failing argument's index.
    fn set_all(&self, k: &ocl::core::Kernel) -> std::result::Result<(), (u32, ocl::core::Error)>;
}

/// A value that one kernel parameter takes: a device buffer (null for `None`), a scalar,
/// a `bool` (an `int` flag) or a `__local` array ([`Local`]).
pub(crate) trait KernelArg {
    /// OpenCL C type names the parameter may have for this Rust type.
    const CL_TYPES: &'static [&'static str];
    /// Sets argument `i` of `k`.
    fn set(&self, k: &ocl::core::Kernel, i: u32) -> ocl::core::Result<()>;
}

/// The element type of a device buffer and the pointer types a kernel may declare for it.
pub(crate) trait BufferElem: OclPrm {
    /// E.g. `float*`, `float4*` for `f32`.
    const PTR_TYPES: &'static [&'static str];
}
impl BufferElem for f32 {
    const PTR_TYPES: &'static [&'static str] = &["float*", "float4*", "float8*", "float16*"];
}
impl BufferElem for i32 {
    const PTR_TYPES: &'static [&'static str] = &["int*", "int2*", "int4*"];
}
impl BufferElem for u32 {
    const PTR_TYPES: &'static [&'static str] = &["uint*", "uint2*", "uint4*"];
}
impl BufferElem for u64 {
    const PTR_TYPES: &'static [&'static str] = &["ulong*"];
}

impl<T: BufferElem> KernelArg for &Buffer<T> {
    const CL_TYPES: &'static [&'static str] = T::PTR_TYPES;
    fn set(&self, k: &ocl::core::Kernel, i: u32) -> ocl::core::Result<()> {
        ocl::core::set_kernel_arg(k, i, ArgVal::mem(self.as_core()))
    }
}

/// An optional buffer: the kernel receives a null pointer for `None` and tests for it.
impl<T: BufferElem> KernelArg for Option<&Buffer<T>> {
    const CL_TYPES: &'static [&'static str] = T::PTR_TYPES;
    fn set(&self, k: &ocl::core::Kernel, i: u32) -> ocl::core::Result<()> {
        match self {
            Some(b) => ocl::core::set_kernel_arg(k, i, ArgVal::mem(b.as_core())),
            None => ocl::core::set_kernel_arg(k, i, ArgVal::mem_null()),
        }
    }
}

macro_rules! scalar_arg {
    ($t:ty, $cl:literal) => {
        impl KernelArg for $t {
            const CL_TYPES: &'static [&'static str] = &[$cl];
            fn set(&self, k: &ocl::core::Kernel, i: u32) -> ocl::core::Result<()> {
                ocl::core::set_kernel_arg(k, i, ArgVal::scalar(self))
            }
        }
    };
}
scalar_arg!(u32, "uint");
scalar_arg!(i32, "int");
scalar_arg!(f32, "float");

/// A flag the kernel receives as an `int` (0 or 1).
impl KernelArg for bool {
    const CL_TYPES: &'static [&'static str] = &["int"];
    fn set(&self, k: &ocl::core::Kernel, i: u32) -> ocl::core::Result<()> {
        ocl::core::set_kernel_arg(k, i, ArgVal::scalar(&(*self as i32)))
    }
}

/// A `__local uint` array of this many elements.
pub(crate) struct Local(pub usize);

impl KernelArg for Local {
    const CL_TYPES: &'static [&'static str] = &["uint*"];
    fn set(&self, k: &ocl::core::Kernel, i: u32) -> ocl::core::Result<()> {
        ocl::core::set_kernel_arg(k, i, ArgVal::local::<u32>(&self.0))
    }
}

/// Declares a kernel's arguments struct: one field per parameter, named and ordered as in
/// the kernel source, each of a [`KernelArg`] type. [`Cl::kernel`] checks the declaration
/// against the kernel (names, count and types); [`launch`] sets the fields in order.
macro_rules! kernel_args {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident $(<$lt:lifetime>)? { $($(#[$fmeta:meta])* $field:ident : $ty:ty),* $(,)? }
    ) => {
        $(#[$meta])*
        $vis struct $name $(<$lt>)? {
            $($(#[$fmeta])* pub $field: $ty,)*
        }
        impl $(<$lt>)? $crate::cl::KernelArgs for $name $(<$lt>)? {
            const PARAMS: &'static [$crate::cl::Param] =
                &[$((stringify!($field), <$ty as $crate::cl::KernelArg>::CL_TYPES)),*];
            fn set_all(&self, k: &ocl::core::Kernel) -> std::result::Result<(), (u32, ocl::core::Error)> {
                let mut i = 0u32;
                $(
                    $crate::cl::KernelArg::set(&self.$field, k, i).map_err(|e| (i, e))?;
                    i += 1;
                )*
                let _ = i;
                Ok(())
            }
        }
    };
}
pub(crate) use kernel_args;

/// Compiler options for every program: correctly rounded `/` and `sqrt` so the kernels
/// and the CPU twin agree to the last bit wherever the arithmetic is the same
/// (`FP_CONTRACT OFF` comes from the generated header).
/// `-cl-kernel-arg-info` lets [`Cl::kernel`] check every arguments struct against its kernel.
const BUILD_OPTIONS: &str = "-cl-fp32-correctly-rounded-divide-sqrt -cl-std=CL1.2 -cl-kernel-arg-info";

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
        use ocl::enums::{DeviceInfo, DeviceInfoResult};
        let info = self.device.info(DeviceInfo::Type);
        matches!(info, Ok(DeviceInfoResult::Type(t)) if t.contains(ocl::flags::DEVICE_TYPE_CPU))
    }

    /// Whether the device reports the extension `name`.
    pub fn has_extension(&self, name: &str) -> bool {
        use ocl::enums::{DeviceInfo, DeviceInfoResult};
        let info = self.device.info(DeviceInfo::Extensions);
        matches!(info, Ok(DeviceInfoResult::Extensions(e)) if e.split_whitespace().any(|x| x == name))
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

    /// Builds `kernels/<stem>.cl` (given as `src`, with any defines of its own first)
    /// behind the generated header.
    pub fn program(&self, stem: &str, src: &str) -> Result<Program> {
        let full = format!("{}\n{}\n{}", crate::sh::cl_header(), SH_CL, src);
        Program::builder()
            .src(full)
            .devices(self.device)
            .cmplr_opt(BUILD_OPTIONS)
            .build(&self.context)
            .map_err(|e| Error::KernelBuild { kernel: stem.into(), log: e.to_string() })
    }

    /// Kernel `name` of a built program, taking arguments `A`: the kernel's parameters
    /// must be `A`'s, by name, count and type (an [`Error::KernelBuild`] naming the first
    /// mismatch otherwise; a device that keeps no argument information skips the check).
    pub fn kernel<A: KernelArgs>(&self, program: &Program, name: &'static str) -> Result<Kernel> {
        let k = ocl::core::create_kernel(program.as_core(), name)
            .map_err(|e| Error::cl(format!("creating kernel {name}"), e))?;
        check_params(&k, name, A::PARAMS)?;
        Ok(Kernel { k, name, params: A::PARAMS })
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
/// listing retries `CL_PLATFORM_NOT_FOUND_KHR` for seconds (and `Platform::list` then
/// panics; decision 0018). This asks `clGetPlatformIDs` for the count directly, 5 times
/// 100 ms apart.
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

/// Checks the parameters of kernel `k` (`name`) against `params`, from the kernel's own
/// argument information.
fn check_params(k: &ocl::core::Kernel, name: &str, params: &[Param]) -> Result<()> {
    use ocl::core::{KernelArgInfo, KernelArgInfoResult, KernelInfo, KernelInfoResult};
    let bad = |why: String| Error::KernelBuild { kernel: name.to_string(), log: why };
    let count = match ocl::core::get_kernel_info(k, KernelInfo::NumArgs) {
        Ok(KernelInfoResult::NumArgs(n)) => n as usize,
        _ => return Err(bad("the kernel's argument count cannot be read".into())),
    };
    if count != params.len() {
        return Err(bad(format!(
            "kernel {name} takes {count} arguments, its arguments struct declares {}",
            params.len()
        )));
    }
    for (i, (field, types)) in params.iter().enumerate() {
        let info = |what| ocl::core::get_kernel_arg_info(k, i as u32, what, None);
        let (Ok(KernelArgInfoResult::Name(pname)), Ok(KernelArgInfoResult::TypeName(ptype))) =
            (info(KernelArgInfo::Name), info(KernelArgInfo::TypeName))
        else {
            // No argument information kept (allowed by drivers that ignore -cl-kernel-arg-info).
            return Ok(());
        };
        if pname != *field {
            return Err(bad(format!(
                "kernel {name} argument {i} is `{pname}`, its arguments struct has `{field}` there"
            )));
        }
        if !types.contains(&ptype.as_str()) {
            return Err(bad(format!(
                "kernel {name} argument {i} (`{pname}`) is {ptype}, the struct field takes one of {types:?}"
            )));
        }
    }
    Ok(())
}

/// Kernel events per pipeline stage, turned into milliseconds after the queue finishes.
#[derive(Default)]
pub(crate) struct StageEvents {
    events: Vec<(&'static str, &'static str, Event)>,
}

impl StageEvents {
    /// Events recorded so far (a mark for [`StageEvents::relabel_from`]).
    pub fn len(&self) -> usize {
        self.events.len()
    }

    /// Files the events recorded since mark `first` under `stage`.
    pub fn relabel_from(&mut self, first: usize, stage: &'static str) {
        for e in &mut self.events[first..] {
            e.0 = stage;
        }
    }

    /// Sums device time per stage (ms), stages in first-seen order.
    pub fn millis(&self) -> Result<Vec<(String, f64)>> {
        self.sum_by(|stage, _| stage)
    }

    /// Sums device time per kernel (ms), kernels in first-seen order.
    pub fn millis_by_kernel(&self) -> Result<Vec<(String, f64)>> {
        self.sum_by(|_, kernel| kernel)
    }

    /// Device ms of every launch in order, named by kernel (`LPV_PROFILE=launches`).
    pub fn millis_by_launch(&self) -> Result<Vec<(String, f64)>> {
        let mut out = Vec::new();
        for (i, (_, kernel, _)) in self.events.iter().enumerate() {
            let one = StageEvents { events: vec![self.events[i].clone()] };
            out.push((kernel.to_string(), one.sum_by(|_, k| k)?[0].1));
        }
        Ok(out)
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

/// Enqueues `kernel` over `global` (1–3 dims) with optional `local` size and the arguments
/// `args` (the struct it was created with: checked), recording its event under `stage`.
pub(crate) fn launch<A: KernelArgs>(
    cl: &Cl,
    kernel: &Kernel,
    global: &[usize],
    local: Option<&[usize]>,
    args: &A,
    stage: &'static str,
    events: &mut StageEvents,
) -> Result<()> {
    let (k, name) = (&kernel.k, kernel.name);
    if kernel.params != A::PARAMS {
        return Err(Error::Config(format!("kernel {name} launched with the arguments struct of another signature")));
    }
    args.set_all(k)
        .map_err(|(i, e)| Error::cl(format!("setting argument {i} (`{}`) of {name}", A::PARAMS[i as usize].0), e))?;
    let dims = global.len() as u32;
    let mut g = [1usize; 3];
    g[..global.len()].copy_from_slice(global);
    let l = local.map(|l| {
        let mut a = [1usize; 3];
        a[..l.len()].copy_from_slice(l);
        a
    });
    let mut ev = Event::empty();
    // SAFETY: every argument was set above with a type the kernel's parameters were
    // checked to take (Cl::kernel); sizes are checked by the stage modules that own the
    // buffers.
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

#[cfg(test)]
mod tests {
    use super::*;

    kernel_args! {
        struct Right<'a> { a: &'a Buffer<f32>, n: u32, flag: bool, out: Option<&'a Buffer<f32>> }
    }
    kernel_args! {
        struct Renamed<'a> { a: &'a Buffer<f32>, count: u32, flag: bool, out: Option<&'a Buffer<f32>> }
    }
    kernel_args! {
        struct Retyped<'a> { a: &'a Buffer<i32>, n: u32, flag: bool, out: Option<&'a Buffer<f32>> }
    }
    kernel_args! {
        struct Short<'a> { a: &'a Buffer<f32>, n: u32 }
    }

    const SRC: &str = "__kernel void k(__global const float* a, uint n, int flag, __global float* out) {
        size_t i = get_global_id(0);
        if (out != 0 && i < n) out[i] = flag ? a[i] + 1.0f : a[i];
    }";

    #[test]
    #[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
    fn arguments_structs_are_checked_against_their_kernel_and_null_buffers_reach_it() {
        let cl = Cl::new().unwrap_or_else(|e| panic!("this test needs an OpenCL device: {e}"));
        let p = cl.program("test", SRC).unwrap();
        let k = cl.kernel::<Right>(&p, "k").unwrap();
        for (e, words) in [
            (cl.kernel::<Renamed>(&p, "k").err(), "argument 1 is `n`, its arguments struct has `count`"),
            (cl.kernel::<Retyped>(&p, "k").err(), "argument 0 (`a`) is float*"),
            (cl.kernel::<Short>(&p, "k").err(), "takes 4 arguments, its arguments struct declares 2"),
        ] {
            let e = e.expect("a mismatch is refused").to_string();
            assert!(e.contains(words), "{e}");
        }
        let (a, out) = (cl.buffer::<f32>(4).unwrap(), cl.buffer::<f32>(4).unwrap());
        cl.upload(&a, &[1.0, 2.0, 3.0, 4.0]).unwrap();
        let mut ev = StageEvents::default();
        launch(&cl, &k, &[4], None, &Right { a: &a, n: 4, flag: true, out: Some(&out) }, "t", &mut ev).unwrap();
        // A null buffer: the kernel sees 0 and writes nothing.
        launch(&cl, &k, &[4], None, &Right { a: &a, n: 4, flag: false, out: None }, "t", &mut ev).unwrap();
        cl.finish().unwrap();
        assert_eq!(cl.download(&out, 4).unwrap(), [2.0, 3.0, 4.0, 5.0]);
        // Another signature's struct is refused at launch.
        let e = launch(&cl, &k, &[4], None, &Short { a: &a, n: 4 }, "t", &mut ev).unwrap_err().to_string();
        assert!(e.contains("arguments struct of another signature"), "{e}");
    }
}
