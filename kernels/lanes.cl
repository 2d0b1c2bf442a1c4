// The work-item layouts' lane types, shared by the gather's two marches
// (kernels/gather_march.cl, kernels/gather_probes.cl): src/gather.rs compiles them after
// this file with LANES 1 (one cell or probe per work-item: GPUs) and LANES 16 (16 of a row
// per work-item in float16/int16 lanes: CPU devices, PoCL vectorises only explicit
// vectors, pocl-limits.md §2), and kernels/lanes_end.cl after them.
#if LANES == 16
#define REALV float16
#define INTV int16
#define UINTV uint16
#define ANY(m) any(m)
#define LOADW(p, i) gw16((p), (i))
#define AS_REALV as_float16
#define AS_INTV as_int16
#define AS_UINTV as_uint16
#define CONVERT_REALV convert_float16
#define CONVERT_INTV convert_int16
#define MTRUE ((int16)(-1))
#define LANE_IDS ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define STOREV(v, p) vstore16((v), 0, (p))
#define LOADV(p) vload16(0, (p))
#define LANE0(v) ((v).s0)
#elif LANES == 1
#define REALV float
#define INTV int
#define UINTV uint
#define ANY(m) (m)
#define LOADW(p, i) ((p)[i])
#define AS_REALV as_float
#define AS_INTV as_int
#define AS_UINTV as_uint
#define CONVERT_REALV convert_float
#define CONVERT_INTV convert_int
#define MTRUE 1
#define LANE_IDS 0
#define STOREV(v, p) ((p)[0] = (v))
#define LOADV(p) ((p)[0])
#define LANE0(v) (v)
#else
#error "LANES must be 1 or 16"
#endif
// A lane mask's complement: comparisons give -1 (vectors) or 1 (scalars) for true.
#define NOT(m) ((m) == (INTV)(0))
