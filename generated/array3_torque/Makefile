# Builds the array3_torque model (its functions and the simulation core) as a static and a shared
# library into $(BUILD), and with `make examples` the examples. Needs only a C99 compiler. CFLAGS
# may be set freely (default -O2); -std=c99 and -fPIC are always added.
# `make WERROR=1` adds -Wall -Wextra -Werror.
CC ?= cc
CFLAGS ?= -O2
BUILD ?= build
SRC := $(dir $(lastword $(MAKEFILE_LIST)))
override CFLAGS += -std=c99 -fPIC $(if $(WERROR),-Wall -Wextra -Werror)
HEADERS := $(SRC)array3_torque.h $(SRC)array3_torque_parameters.h $(SRC)array3_torque_sim.h $(SRC)sim_core.h $(SRC)sim_tables.h
OBJECTS := $(BUILD)/array3_torque.o $(BUILD)/array3_torque_forward_dynamics.o $(BUILD)/array3_torque_implicit_dynamics_jvp.o $(BUILD)/array3_torque_implicit_dynamics.o $(BUILD)/array3_torque_mass_matrix.o $(BUILD)/sim_tables.o $(BUILD)/sim_steppers.o $(BUILD)/sim_observers.o $(BUILD)/sim_events.o $(BUILD)/sim_api.o

all: $(BUILD)/libarray3_torque.a $(BUILD)/libarray3_torque.so

$(BUILD)/array3_torque.o: $(SRC)array3_torque.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_torque.c -o $@

$(BUILD)/array3_torque_forward_dynamics.o: $(SRC)array3_torque_forward_dynamics.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_torque_forward_dynamics.c -o $@

$(BUILD)/array3_torque_implicit_dynamics_jvp.o: $(SRC)array3_torque_implicit_dynamics_jvp.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_torque_implicit_dynamics_jvp.c -o $@

$(BUILD)/array3_torque_implicit_dynamics.o: $(SRC)array3_torque_implicit_dynamics.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_torque_implicit_dynamics.c -o $@

$(BUILD)/array3_torque_mass_matrix.o: $(SRC)array3_torque_mass_matrix.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_torque_mass_matrix.c -o $@

$(BUILD)/sim_tables.o: $(SRC)sim_tables.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)sim_tables.c -o $@

$(BUILD)/sim_steppers.o: $(SRC)sim_steppers.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)sim_steppers.c -o $@

$(BUILD)/sim_observers.o: $(SRC)sim_observers.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)sim_observers.c -o $@

$(BUILD)/sim_events.o: $(SRC)sim_events.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)sim_events.c -o $@

$(BUILD)/sim_api.o: $(SRC)sim_api.c $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)sim_api.c -o $@

$(BUILD)/libarray3_torque.a: $(OBJECTS)
	$(AR) rcs $@ $^

$(BUILD)/libarray3_torque.so: $(OBJECTS)
	$(CC) -shared -o $@ $^ -lm

examples: $(BUILD)/array3_torque_deploy $(BUILD)/array3_torque_realtime

$(BUILD)/array3_torque_deploy: $(SRC)examples/deploy.c $(BUILD)/libarray3_torque.a
	$(CC) $(CFLAGS) -I$(SRC) $(SRC)examples/deploy.c $(BUILD)/libarray3_torque.a -o $@ -lm

$(BUILD)/array3_torque_realtime: $(SRC)examples/realtime.c $(BUILD)/libarray3_torque.a
	$(CC) $(CFLAGS) -I$(SRC) $(SRC)examples/realtime.c $(BUILD)/libarray3_torque.a -o $@ -lm

clean:
	rm -f $(OBJECTS) $(BUILD)/libarray3_torque.a $(BUILD)/libarray3_torque.so $(BUILD)/array3_torque_deploy $(BUILD)/array3_torque_realtime

.PHONY: all examples clean
