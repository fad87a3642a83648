# Vulkan for the engine on a machine this repository did not set up (sourced by scripts/gpu-check.sh
# and scripts/gpu-train.sh): the bundled loader only where the machine has none, and an NVIDIA ICD
# file where only the driver library is there (containers started without the graphics capability).
#
#   source scripts/vulkan-env.sh; vulkan_env LIBDIR WORKDIR
#
# LIBDIR may hold a libvulkan.so.1; an ICD file, when one is needed, is written into WORKDIR.
# Exports LD_LIBRARY_PATH, VK_ICD_FILENAMES and VK_DRIVER_FILES as needed and sets vk_setup to a
# sentence saying what it did. lib_path NAME prints where the dynamic linker finds a library.

lib_path() {  # lib_path NAME: print where the dynamic linker finds NAME; fail if nowhere
    local c
    for c in ldconfig /sbin/ldconfig /usr/sbin/ldconfig; do
        if command -v "$c" >/dev/null 2>&1; then
            "$c" -p 2>/dev/null | awk -v n="$1" '$1 == n { print $NF; found = 1; exit } END { exit !found }'
            return
        fi
    done
    for c in /lib/x86_64-linux-gnu /usr/lib/x86_64-linux-gnu /usr/lib64 /usr/lib /lib64; do
        [ -e "$c/$1" ] && { echo "$c/$1"; return 0; }
    done
    return 1
}
has_lib() { lib_path "$1" > /dev/null; }  # has_lib NAME: the dynamic linker finds NAME

vulkan_env() {
    local libdir=$1 workdir=$2 have_icd=0 f
    vk_setup="system loader and drivers"
    if ! has_lib libvulkan.so.1 && [ -f "$libdir/libvulkan.so.1" ]; then
        export LD_LIBRARY_PATH="$libdir${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
        vk_setup="bundled libvulkan.so.1 (the machine has no Vulkan loader)"
    fi
    for f in /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json /usr/local/share/vulkan/icd.d/*.json; do
        [ -f "$f" ] && have_icd=1
    done
    if [ "$have_icd" = 0 ] && [ -z "${VK_ICD_FILENAMES:-}${VK_DRIVER_FILES:-}" ]; then
        if has_lib libGLX_nvidia.so.0; then
            printf '{"file_format_version": "1.0.0", "ICD": {"library_path": "libGLX_nvidia.so.0", "api_version": "1.3.0"}}\n' \
                > "$workdir/nvidia_icd.json"
            export VK_ICD_FILENAMES="$workdir/nvidia_icd.json" VK_DRIVER_FILES="$workdir/nvidia_icd.json"
            vk_setup="$vk_setup; no ICD file: wrote one for libGLX_nvidia.so.0"
        else
            vk_setup="$vk_setup; no Vulkan ICD file found"
        fi
    fi
}
