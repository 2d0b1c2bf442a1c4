// Shared SH helpers, prepended (after the generated constant header) to every stage.
// The CPU twin mirrors these in src/cpu/propagate.rs with the same operation order.

// Energy policy (propagate::EnergyPolicy::id).
#define POLICY_SIGNED 0
#define POLICY_CLAMP 1
#define POLICY_RESCALE 2

// Scale factor r in [0,1] that makes a source cell's clamped face fluxes
// sum(w_f * max(I(w_c),0)) * r equal its 2-band flux 2*sqrt(pi)*c0; I is evaluated
// with the transport's table `ev` (FACE_EVAL or FACE_EVAL_DIR).
#define DEFINE_RESCALE(T, NAME)                                                   \
  inline T NAME(T c0, T c1, T c2, T c3, __constant float4* ev) {                  \
    T p = (T)(0.0f);                                                              \
    for (int f = 0; f < 30; f++) {                                                \
      float4 e = ev[f];                                                           \
      T i = c0 * e.x + c1 * e.y + c2 * e.z + c3 * e.w;                            \
      p = p + FACE_WEIGHT[f] * fmax(i, (T)(0.0f));                                \
    }                                                                             \
    T s = FLUX_FROM_C0 * c0;                                                      \
    T r = fmax(fmin(s / p, (T)(1.0f)), (T)(0.0f));                                \
    return select((T)(0.0f), r, p > (T)(0.0f));                                   \
  }
DEFINE_RESCALE(float16, rescale16)
