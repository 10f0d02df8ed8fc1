# Builds the array3_stribeck model as a static and a shared library into $(BUILD). Needs only a C99
# compiler. CFLAGS may be set freely (default -O2); -std=c99 and -fPIC are always added.
# `make WERROR=1` adds -Wall -Wextra -Werror.
CC ?= cc
CFLAGS ?= -O2
BUILD ?= build
SRC := $(dir $(lastword $(MAKEFILE_LIST)))
override CFLAGS += -std=c99 -fPIC $(if $(WERROR),-Wall -Wextra -Werror)

all: $(BUILD)/libarray3_stribeck.a $(BUILD)/libarray3_stribeck.so

$(BUILD)/array3_stribeck.o: $(SRC)array3_stribeck.c $(SRC)array3_stribeck.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_stribeck.c -o $@

$(BUILD)/libarray3_stribeck.a: $(BUILD)/array3_stribeck.o
	$(AR) rcs $@ $^

$(BUILD)/libarray3_stribeck.so: $(BUILD)/array3_stribeck.o
	$(CC) -shared -o $@ $^ -lm

clean:
	rm -f $(BUILD)/array3_stribeck.o $(BUILD)/libarray3_stribeck.a $(BUILD)/libarray3_stribeck.so

.PHONY: all clean
