#!/usr/bin/env bash
# Makes sure an OpenCL ICD loader (with the libOpenCL.so link the `ocl` crate links
# against) and the PoCL CPU device are installed; installs them with apt-get when missing.
# Idempotent: does nothing when both are present.
set -euo pipefail

have_loader() {
    ldconfig -p 2>/dev/null | grep -qE 'libOpenCL\.so[[:space:]]' && return 0
    local f
    for f in /usr/lib/*/libOpenCL.so /usr/lib/libOpenCL.so /usr/lib64/libOpenCL.so; do
        [ -e "$f" ] && return 0
    done
    return 1
}

have_pocl() {
    [ -e /etc/OpenCL/vendors/pocl.icd ]
}

if have_loader && have_pocl; then
    echo "setup: OpenCL ICD loader (libOpenCL.so) and PoCL (/etc/OpenCL/vendors/pocl.icd) present; nothing to do"
    exit 0
fi

have_loader || echo "setup: OpenCL ICD loader development library (libOpenCL.so) missing"
have_pocl || echo "setup: PoCL ICD (/etc/OpenCL/vendors/pocl.icd) missing"

if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: error: apt-get not found; install an OpenCL ICD loader (libOpenCL.so) and PoCL by hand" >&2
    exit 1
fi

if [ "$(id -u)" -eq 0 ]; then
    SUDO=()
elif command -v sudo >/dev/null 2>&1; then
    SUDO=(sudo)
else
    echo "setup: error: not root and sudo not found; as root run:" >&2
    echo "  apt-get update && apt-get install -y pocl-opencl-icd ocl-icd-opencl-dev clinfo" >&2
    exit 1
fi

echo "setup: installing pocl-opencl-icd ocl-icd-opencl-dev clinfo with apt-get ${SUDO[*]:+(via sudo)}"
"${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update
"${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y pocl-opencl-icd ocl-icd-opencl-dev clinfo
echo "setup: done"
