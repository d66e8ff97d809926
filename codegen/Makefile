# Builds the stand-alone harness for one generated solver, without Python:
#   make SOLVER=<name> SRC=<dir>/<name>.c CASADI_DIR=<casadi package folder> LIBS=-ldaqp
CC        ?= gcc
CFLAGS    ?= -O3 -Wall -Werror
SOLVER    ?= $(error set SOLVER to the generated function name)
SRC       ?= $(error set SRC to the generated C file)
CASADI_DIR?= $(shell python3 -c "import casadi, os; print(os.path.dirname(casadi.__file__))")
LIBS      ?= -ldaqp
OUT       ?= harness_$(SOLVER)

$(OUT): main.c $(SRC)
	$(CC) $(CFLAGS) -DSOLVER=$(SOLVER) -include $(basename $(SRC)).h main.c $(SRC) \
	  -I$(CASADI_DIR)/include -L$(CASADI_DIR) $(LIBS) -lm -Wl,-rpath,$(CASADI_DIR) -o $(OUT)

.PHONY: clean
clean:
	rm -f harness_*
