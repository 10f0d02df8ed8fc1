# Builds the array3_stribeck model as a static and a shared library. Needs only a C99 compiler.
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror

all: libarray3_stribeck.a libarray3_stribeck.so

array3_stribeck.o: array3_stribeck.c array3_stribeck.h
	$(CC) $(CFLAGS) -fPIC -c array3_stribeck.c -o array3_stribeck.o

libarray3_stribeck.a: array3_stribeck.o
	$(AR) rcs $@ $^

libarray3_stribeck.so: array3_stribeck.o
	$(CC) -shared -o $@ $^ -lm

clean:
	rm -f array3_stribeck.o libarray3_stribeck.a libarray3_stribeck.so

.PHONY: all clean
