# The layers of hilstand's modules, checked when the build is configured.
#
# Each module declares its layer (hilstand_module(... LAYER n)). A module may
# link only modules of a strictly lower layer, and a core module (a directory
# under src/) never links a driver (under drivers/). hilstand_check_layers()
# runs once every module is declared and stops the configuration at the first
# edge that breaks either rule, naming both modules and their layers.
#
# The check works on what the modules declare, not on targets, so that
# tests/layers/ can prove it fires on a small project of its own without a
# compiler.
#
#   hilstand_declare_layer(NAME LAYER n DIR dir LINKS targets...)
#   hilstand_check_layers()
# LINKS may hold any targets; only those declared here (hilstand modules) are checked.

function(hilstand_declare_layer name)
  cmake_parse_arguments(ARG "" "LAYER;DIR" "LINKS" ${ARGN})
  if(NOT DEFINED ARG_LAYER OR NOT ARG_LAYER MATCHES "^[0-9]+$")
    message(FATAL_ERROR "module ${name} (${ARG_DIR}): LAYER must be a whole number, got '${ARG_LAYER}' "
                        "(docs/architecture.md lists the layers)")
  endif()
  set_property(GLOBAL APPEND PROPERTY HILSTAND_LAYERED_MODULES ${name})
  set_property(GLOBAL PROPERTY HILSTAND_LAYER_${name} ${ARG_LAYER})
  set_property(GLOBAL PROPERTY HILSTAND_DIR_${name} ${ARG_DIR})
  set_property(GLOBAL PROPERTY HILSTAND_LINKS_${name} ${ARG_LINKS})
endfunction()

function(hilstand_check_layers)
  get_property(modules GLOBAL PROPERTY HILSTAND_LAYERED_MODULES)
  set(problems "")
  foreach(m IN LISTS modules)
    get_property(layer GLOBAL PROPERTY HILSTAND_LAYER_${m})
    get_property(dir GLOBAL PROPERTY HILSTAND_DIR_${m})
    get_property(links GLOBAL PROPERTY HILSTAND_LINKS_${m})
    foreach(dep IN LISTS links)
      if(NOT dep IN_LIST modules)
        continue()  # a library from outside (Eigen, fmt, ...)
      endif()
      get_property(dep_layer GLOBAL PROPERTY HILSTAND_LAYER_${dep})
      get_property(dep_dir GLOBAL PROPERTY HILSTAND_DIR_${dep})
      if(dir MATCHES "^src/" AND dep_dir MATCHES "^drivers/")
        string(APPEND problems "\n  ${m} (${dir}) links the driver ${dep} (${dep_dir}): the core never links a driver; "
                               "define an interface in ${dir} and implement it in drivers/")
      elseif(NOT dep_layer LESS layer)
        string(APPEND problems "\n  ${m} (${dir}, layer ${layer}) links ${dep} (${dep_dir}, layer ${dep_layer}): "
                               "a module links only lower layers; move the shared code down, or raise ${m}'s layer "
                               "if nothing below ${m} needs it")
      endif()
    endforeach()
  endforeach()
  if(problems)
    message(FATAL_ERROR "hilstand: the module layers are broken (cmake/layers.cmake):${problems}")
  endif()
endfunction()
