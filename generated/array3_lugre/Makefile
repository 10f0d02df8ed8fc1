# Builds the array3_lugre model as a static and a shared library into $(BUILD). Needs only a C99
# compiler. CFLAGS may be set freely (default -O2); -std=c99 and -fPIC are always added.
# `make WERROR=1` adds -Wall -Wextra -Werror.
CC ?= cc
CFLAGS ?= -O2
BUILD ?= build
SRC := $(dir $(lastword $(MAKEFILE_LIST)))
override CFLAGS += -std=c99 -fPIC $(if $(WERROR),-Wall -Wextra -Werror)

all: $(BUILD)/libarray3_lugre.a $(BUILD)/libarray3_lugre.so

$(BUILD)/array3_lugre.o: $(SRC)array3_lugre.c $(SRC)array3_lugre.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $(SRC)array3_lugre.c -o $@

$(BUILD)/libarray3_lugre.a: $(BUILD)/array3_lugre.o
	$(AR) rcs $@ $^

$(BUILD)/libarray3_lugre.so: $(BUILD)/array3_lugre.o
	$(CC) -shared -o $@ $^ -lm

clean:
	rm -f $(BUILD)/array3_lugre.o $(BUILD)/libarray3_lugre.a $(BUILD)/libarray3_lugre.so

.PHONY: all clean
