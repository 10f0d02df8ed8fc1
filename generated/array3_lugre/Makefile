# Builds the array3_lugre model as a static and a shared library. Needs only a C99 compiler.
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror

all: libarray3_lugre.a libarray3_lugre.so

array3_lugre.o: array3_lugre.c array3_lugre.h
	$(CC) $(CFLAGS) -fPIC -c array3_lugre.c -o array3_lugre.o

libarray3_lugre.a: array3_lugre.o
	$(AR) rcs $@ $^

libarray3_lugre.so: array3_lugre.o
	$(CC) -shared -o $@ $^ -lm

clean:
	rm -f array3_lugre.o libarray3_lugre.a libarray3_lugre.so

.PHONY: all clean
