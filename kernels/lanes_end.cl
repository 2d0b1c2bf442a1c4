// Ends a LANES section (kernels/lanes.cl).
#undef REALV
#undef INTV
#undef UINTV
#undef ANY
#undef LOADW
#undef AS_REALV
#undef AS_INTV
#undef AS_UINTV
#undef CONVERT_REALV
#undef CONVERT_INTV
#undef MTRUE
#undef LANE_IDS
#undef STOREV
#undef LOADV
#undef LANE0
#undef NOT
