"""The stand-alone C harness (Makefile, main.c, main_warm.c), shipped as package data of casadi_rmpc."""
