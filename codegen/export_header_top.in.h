#ifndef @N@_H
#define @N@_H

#ifdef @N@_SINGLE_PRECISION
typedef float @name@_real;
#else
typedef double @name@_real;
#endif

#define @N@_NX @nx@
#define @N@_NU @nu@
