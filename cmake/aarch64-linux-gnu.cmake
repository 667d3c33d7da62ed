# CMake toolchain file: cross-compile for 64-bit Arm Linux with Debian's cross compiler
# (apt-get install g++-aarch64-linux-gnu qemu-user), static executables that run under
# qemu-aarch64 on an x86-64 host. The aarch64 preset of CMakePresets.json uses it:
#   cmake --preset aarch64 && cmake --build --preset aarch64 && ctest --preset aarch64
#
# The dependencies (Eigen3, nlohmann_json, doctest) are header-only and architecture-
# independent, so the host's CMake packages are used: packages and headers are looked
# up in the target root first, then on the host; libraries and programs stay apart.

set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)

# Debian's multiarch cross root: /usr/aarch64-linux-gnu/{include,lib}.
set(CMAKE_FIND_ROOT_PATH /usr/aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)   # build tools run on the host
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)    # never link an x86-64 library
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)    # header-only packages from the host
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)

# Static executables: qemu-aarch64 runs them by hand without a target library path. A
# target whose BBOXPRED_LINK_DYNAMIC property is true links dynamically instead (the
# -static is a link option below, per target, not a flag of every link); the emulator,
# which CTest puts before every test executable, gives those the cross C library.
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64 -L /usr/aarch64-linux-gnu)

# The host packages' imported targets name the host's /usr/include (nlohmann_json,
# doctest). As -isystem it would be searched before the cross compiler's own C library
# headers, so it is declared implicit (CMake then leaves it off the command line) and
# searched last instead, after every target header: only what the target root lacks
# (nlohmann/, doctest/) is taken from it. Eigen keeps its own /usr/include/eigen3.
set(CMAKE_CXX_FLAGS_INIT "-idirafter /usr/include")
set(CMAKE_PROJECT_INCLUDE ${CMAKE_CURRENT_LIST_DIR}/aarch64-linux-gnu.cmake)
if(DEFINED CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)  # true only once project() has run
  list(APPEND CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES /usr/include)
  # The executables' -static (above), for every directory of the project.
  add_link_options("$<$<AND:$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>,$<NOT:$<BOOL:$<TARGET_PROPERTY:BBOXPRED_LINK_DYNAMIC>>>>:-static>")
endif()
