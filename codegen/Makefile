# Builds the stand-alone harness for one generated solver, without Python:
#   make SOLVER=<name> SRC=<dir>/<name>.c CASADI_DIR=<casadi package folder> LIBS=-ldaqp
#   make warm SRC=<dir>/<name>.c OUT=<binary>          (a warm-started DAQP solver)
#   make rti SRC=<dir>/<name>.c OUT=<binary>           (a built real-time iteration, trajopt.rti: links <name>.so)
CC        ?= gcc
CFLAGS    ?= -O3 -Wall -Werror
SOLVER    ?= $(error set SOLVER to the generated function name)
SRC       ?= $(error set SRC to the generated C file)
CASADI_DIR?= $(shell python3 -c "import casadi, os; print(os.path.dirname(casadi.__file__))")
LIBS      ?= -ldaqp
OUT       ?= harness_$(SOLVER)

$(OUT): main.c harness_common.h $(SRC)
	$(CC) $(CFLAGS) -DSOLVER=$(SOLVER) -include $(basename $(SRC)).h main.c $(SRC) \
	  -I$(CASADI_DIR)/include -L$(CASADI_DIR) $(LIBS) -lm -Wl,-rpath,$(CASADI_DIR) -o $(OUT)

# the warm-started DAQP backend (casadi_rmpc.codegen.warm): no CasADi runtime, only libdaqp
warm: main_warm.c harness_common.h $(SRC)
	$(CC) $(CFLAGS) main_warm.c $(SRC) -I$(CASADI_DIR)/include -L$(CASADI_DIR) -ldaqp -lm \
	  -Wl,-rpath,$(CASADI_DIR) -o $(OUT)

# the real-time iteration (casadi_rmpc.trajopt.rti): its prepare, feedback and step functions
rti: main_rti.c harness_common.h $(SRC)
	$(CC) $(CFLAGS) -include $(basename $(SRC)).h main_rti.c $(basename $(SRC)).so -I$(CASADI_DIR)/include -lm \
	  -Wl,-rpath,$(dir $(SRC)) -o $(OUT)

.PHONY: clean warm rti
clean:
	rm -f harness_*
