# The packages the library's link interface names, found the same way by the
# build (cmake/PprnetDependencies.cmake) and by an installed package:
# pprnetConfig.cmake ships this file and includes it before
# pprnetTargets.cmake, so the imported targets the exported pprnet targets
# link to (Eigen3::Eigen, PkgConfig::BULLET64, embree, assimp::assimp,
# OpenCV's, Torch's, ...) exist again in the consumer's project.
#
# In:  pprnet_WITH_TORCH    whether the network modules are built / installed
#      _pprnet_for_config   set by pprnetConfig.cmake: a missing package makes
#                           find_package(pprnet) fail naming it
#                           (find_dependency), instead of stopping here.
macro(_pprnet_find_dep)
  if(_pprnet_for_config)
    find_dependency(${ARGV})
  else()
    find_package(${ARGV} REQUIRED)
  endif()
endmacro()

_pprnet_find_dep(Threads)
_pprnet_find_dep(OpenMP)
_pprnet_find_dep(Eigen3 3.3 NO_MODULE)
_pprnet_find_dep(nlohmann_json 3)
_pprnet_find_dep(fmt)
_pprnet_find_dep(spdlog)
_pprnet_find_dep(PNG)
_pprnet_find_dep(nanoflann)
_pprnet_find_dep(assimp)
_pprnet_find_dep(embree 3)
# OpenCV contrib's surface_matching: the PPF baseline (Drost et al.).
_pprnet_find_dep(OpenCV COMPONENTS core surface_matching)

# Bullet: module mode gives variables, no targets; the double-precision
# build is found through pkg-config (bullet-float64.pc).
_pprnet_find_dep(PkgConfig)
if(NOT TARGET PkgConfig::BULLET64)
  pkg_check_modules(BULLET64 QUIET IMPORTED_TARGET bullet-float64)
  if(NOT BULLET64_FOUND)
    if(_pprnet_for_config)
      set(pprnet_FOUND FALSE)
      set(pprnet_NOT_FOUND_MESSAGE
          "pprnet needs Bullet's double-precision build (pkg-config bullet-float64)")
      return()
    endif()
    message(FATAL_ERROR "pprnet needs Bullet's double-precision build "
                        "(pkg-config bullet-float64; Debian: libbullet-dev)")
  endif()
endif()

if(pprnet_WITH_TORCH)
  _pprnet_find_dep(Torch)
endif()
