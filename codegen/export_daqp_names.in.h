/* @name@: DAQP's external symbols carry the controller's prefix, so several exported
 * controllers link into one program (included first by DAQP's files and by @name@'s own). */
#ifndef @N@_DAQP_NAMES_H
#define @N@_DAQP_NAMES_H
#include "../@name@_config.h"
@lines@
#endif
