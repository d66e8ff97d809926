/* @name@: build configuration (internal; included first by every file of the folder).
 * Define @N@_SINGLE_PRECISION (e.g. -D@N@_SINGLE_PRECISION) to build everything in float. */
#ifndef @N@_CONFIG_H
#define @N@_CONFIG_H
#ifdef @N@_SINGLE_PRECISION
#ifndef DAQP_SINGLE_PRECISION
#define DAQP_SINGLE_PRECISION
#endif
#define casadi_real float
#else
#define casadi_real double
#endif
#define casadi_int int
#endif
