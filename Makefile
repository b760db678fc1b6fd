# pvr - parallel volume ray casting with sort-last compositing.
#
# The one entry point: make deps | all | demo | test | bench | sanitize |
# install | clean. Everything is built out of tree under $(BUILD).
# Backends are switched with PVR_WITH_MPI / PVR_WITH_ZMQ / PVR_WITH_SHM (1/0).

VERSION   := 0.1.0
SOVERSION := 0
PREFIX    ?= /usr/local
BUILD     ?= build

CC  ?= gcc
CXX ?= g++
ifeq ($(origin CC),default)
CC := gcc
endif

JOBS ?= $(shell nproc 2>/dev/null || echo 2)

PVR_WITH_MPI ?= 1
PVR_WITH_ZMQ ?= 1
PVR_WITH_SHM ?= 1

OPT   ?= -O2 -g
SAN   ?=
WARN  := -Wall -Wextra -Wformat=2 -Werror
CSTD  := -std=c99 -pedantic
DEFS  := -D_POSIX_C_SOURCE=200809L -DPVR_VERSION='"$(VERSION)"'
CPPFLAGS_ALL = -Iinclude -Ilib $(DEFS) -MMD -MP
CFLAGS_ALL   := $(CSTD) $(WARN) $(OPT) $(SAN) -fPIC -fopenmp -ffp-contract=off
CXXFLAGS_ALL := -std=c++17 $(WARN) $(OPT) $(SAN) -fPIC

PKG = $(shell pkg-config $(1) 2>/dev/null)
MPI_CFLAGS := $(call PKG,--cflags ompi-c)
MPI_LIBS   := $(call PKG,--libs ompi-c)
ZMQ_CFLAGS := $(call PKG,--cflags libzmq)
ZMQ_LIBS   := $(call PKG,--libs libzmq)
OIIO_CFLAGS := $(call PKG,--cflags OpenImageIO)
OIIO_LIBS   := $(call PKG,--libs OpenImageIO)
CJSON_CFLAGS := $(call PKG,--cflags libcjson)
MHD_LIBS    := $(or $(call PKG,--libs libmicrohttpd),-lmicrohttpd)
CRIT_LIBS   := $(call PKG,--libs criterion)

# --- sources -----------------------------------------------------------------
LIB_C   := $(wildcard lib/*.c lib/composite/*.c lib/io/*.c)
LIB_CXX := $(wildcard lib/io/*.cpp)
TR_C    :=
ifeq ($(PVR_WITH_MPI),1)
TR_C += $(wildcard transports/mpi/*.c)
DEFS += -DPVR_WITH_MPI
EXT_LIBS += $(MPI_LIBS)
endif
ifeq ($(PVR_WITH_ZMQ),1)
TR_C += $(wildcard transports/zmq/*.c)
DEFS += -DPVR_WITH_ZMQ
EXT_LIBS += $(ZMQ_LIBS)
EXT_LIBS += -lsodium
endif
ifeq ($(PVR_WITH_SHM),1)
TR_C += $(wildcard transports/shm/*.c)
DEFS += -DPVR_WITH_SHM
endif
# loop (ranks as threads of one process) needs no library: always built.
TR_C += $(wildcard transports/loop/*.c)
EXT_LIBS += -lteem -lcjson $(OIIO_LIBS) -lz -lstdc++ -lrt -lpthread -lm -fopenmp

# The embedded default dataset, turned into C by a tiny host tool.
HEAD_RAW := data/headsq_64x64x93_int16.raw
HEAD_C   := $(BUILD)/gen/head_data.c

OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(LIB_C) $(TR_C)) \
       $(patsubst %.cpp,$(BUILD)/obj/%.o,$(LIB_CXX)) $(BUILD)/obj/gen/head_data.o

APPS      := $(filter-out examples,$(notdir $(wildcard apps/*)))
APP_BINS  := $(foreach a,$(APPS),$(if $(wildcard apps/$(a)/*.c),$(BUILD)/bin/$(a)))
# apps/examples/*.c: one program each, public API only (built here, and
# against an installed copy by tests/install)
EXAMPLE_BINS := $(patsubst apps/examples/%.c,$(BUILD)/examples/%,$(wildcard apps/examples/*.c))
SUITES    := $(filter-out support progs fuzz stress-data,$(notdir $(wildcard tests/*)))
TEST_BINS := $(foreach s,$(SUITES),$(if $(wildcard tests/$(s)/*.c),$(BUILD)/tests/test-$(s)))
PROG_BINS := $(patsubst tests/progs/%.c,$(BUILD)/tests/progs/%,$(wildcard tests/progs/*.c))
SUPPORT_C := $(wildcard tests/support/*.c)
SUPPORT_O := $(patsubst %.c,$(BUILD)/obj/%.o,$(SUPPORT_C))

LIBA  := $(BUILD)/lib/libpvr.a
LIBSO := $(BUILD)/lib/libpvr.so.$(VERSION)

TEST_DEFS := -DPVR_BUILD_DIR='"$(abspath $(BUILD))"' -DPVR_SOURCE_DIR='"$(abspath .)"'

.PHONY: all deps demo test gallery test-loaded mutate bench bench-peers bench-peers-icet print-ext-libs sanitize install uninstall clean lib apps tests fuzz fuzz-smoke tsan valgrind
all: lib apps tests
lib: $(LIBA) $(LIBSO)
apps: $(APP_BINS) $(EXAMPLE_BINS)
tests: $(TEST_BINS) $(PROG_BINS)

# --- compile -----------------------------------------------------------------
$(BUILD)/obj/transports/mpi/%.o: transports/mpi/%.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS_ALL) $(CFLAGS_ALL) $(MPI_CFLAGS) -c $< -o $@
$(BUILD)/obj/transports/zmq/%.o: transports/zmq/%.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS_ALL) $(CFLAGS_ALL) $(ZMQ_CFLAGS) -c $< -o $@
$(BUILD)/obj/lib/io/%.o: lib/io/%.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS_ALL) $(CFLAGS_ALL) $(CJSON_CFLAGS) -c $< -o $@
$(BUILD)/obj/lib/io/%.o: lib/io/%.cpp
	@mkdir -p $(@D)
	$(CXX) $(CPPFLAGS_ALL) $(CXXFLAGS_ALL) $(OIIO_CFLAGS) -c $< -o $@
$(BUILD)/obj/tests/%.o: tests/%.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS_ALL) -Itests $(TEST_DEFS) $(CFLAGS_ALL) $(MPI_CFLAGS) -c $< -o $@
$(BUILD)/obj/apps/%.o: apps/%.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS_ALL) $(TEST_DEFS) $(CFLAGS_ALL) $(MPI_CFLAGS) -c $< -o $@
$(BUILD)/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS_ALL) $(CFLAGS_ALL) -c $< -o $@

$(BUILD)/host/bin2c: tools/bin2c.c
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $< -o $@
$(HEAD_C): $(HEAD_RAW) $(BUILD)/host/bin2c
	@mkdir -p $(@D)
	$(BUILD)/host/bin2c pvri_head_data $< > $@.tmp && mv $@.tmp $@
$(BUILD)/obj/gen/head_data.o: $(HEAD_C)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) -c $< -o $@

# --- link --------------------------------------------------------------------
$(LIBA): $(OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^
# lib/libpvr.map: the .so exports pvr_* only (pvri_* internals stay local;
# what uses them links libpvr.a, as every app and suite here does).
LIBMAP := lib/libpvr.map
$(LIBSO): $(OBJ) $(LIBMAP)
	@mkdir -p $(@D)
	$(CC) -shared -Wl,-soname,libpvr.so.$(SOVERSION) -Wl,--version-script=$(LIBMAP) $(SAN) -o $@ $(OBJ) $(EXT_LIBS)
	ln -sf libpvr.so.$(VERSION) $(BUILD)/lib/libpvr.so.$(SOVERSION)
	ln -sf libpvr.so.$(SOVERSION) $(BUILD)/lib/libpvr.so

# Objects of one app / one suite ('%' cannot appear literally in a pattern
# rule's prerequisites, so the lists come from functions).
app_objs   = $(patsubst %.c,$(BUILD)/obj/%.o,$(wildcard apps/$(1)/*.c))
suite_objs = $(patsubst %.c,$(BUILD)/obj/%.o,$(wildcard tests/$(1)/*.c))

.SECONDARY:
.SECONDEXPANSION:
$(BUILD)/bin/%: $$(call app_objs,$$*) $(LIBA)
	@mkdir -p $(@D)
	$(CC) $(SAN) -o $@ $(filter %.o,$^) $(LIBA) $(EXT_LIBS)
$(BUILD)/examples/%: apps/examples/%.c $(LIBA)
	@mkdir -p $(@D)
	$(CC) -Iinclude $(CSTD) $(WARN) $(OPT) $(SAN) -fopenmp -o $@ $< $(LIBA) $(EXT_LIBS)
# the viewer alone serves HTTP (libmicrohttpd)
$(BUILD)/bin/pvr-view: EXT_LIBS += $(MHD_LIBS)
$(BUILD)/tests/test-%: $$(call suite_objs,$$*) $(SUPPORT_O) $(LIBA)
	@mkdir -p $(@D)
	$(CC) $(SAN) -o $@ $(filter %.o,$^) $(LIBA) $(CRIT_LIBS) $(EXT_LIBS)
$(BUILD)/tests/progs/%: $(BUILD)/obj/tests/progs/%.o $(SUPPORT_O) $(LIBA)
	@mkdir -p $(@D)
	$(CC) $(SAN) -o $@ $(filter %.o,$^) $(LIBA) $(EXT_LIBS)

# --- the commands of the README ----------------------------------------------
deps:
	@sh scripts/deps.sh

demo: deps
	@$(MAKE) --no-print-directory -j$(JOBS) lib apps
	$(BUILD)/bin/pvr-render builtin:head --tf opaque --shading phong --size 512x512 -o $(BUILD)/demo.png
	@echo "demo image: $(BUILD)/demo.png"

test: deps
	@$(MAKE) --no-print-directory -j$(JOBS) all
	@sh tests/run.sh $(BUILD)

# The suite with a CPU hog on every core (a shared, loaded CI machine).
test-loaded: deps
	@$(MAKE) --no-print-directory -j$(JOBS) all
	@sh scripts/test-loaded.sh $(BUILD)

# Mutation testing of the core files (scripts/mutate.sh; hours, not in CI):
# MUTATE_SAMPLE mutants per file, MUTATE_FILES to choose the files.
mutate: deps
	@sh scripts/mutate.sh $(MUTATE_FILES)

# The README's pictures (docs/gallery/), each with the command that made it.
gallery: deps
	@$(MAKE) --no-print-directory -j$(JOBS) lib apps
	@sh scripts/gallery.sh $(BUILD)

bench: deps
	@$(MAKE) --no-print-directory all
	@sh scripts/bench.sh $(BUILD)

# pvr against other renderers (VTK 9.1) and compositors (IceT 2.2), same
# machine, same run; optional: installs its own Debian packages
# (scripts/peers/deps.sh, scripts/peers/icet.sh), writes $(BUILD)/peers/.
bench-peers: deps
	@$(MAKE) --no-print-directory -j$(JOBS) lib apps
	@sh scripts/bench-peers.sh $(BUILD)
	@sh scripts/peers/icet.sh $(BUILD)

# The IceT half alone. Writes $(BUILD)/peers/icet.csv.
bench-peers-icet: deps
	@$(MAKE) --no-print-directory -j$(JOBS) lib apps
	@sh scripts/peers/icet.sh $(BUILD)

print-ext-libs:
	@echo $(EXT_LIBS)

# ASan + UBSan over the whole suite, in its own build tree.
sanitize: deps
	@$(MAKE) --no-print-directory BUILD=build-san OPT="-O1 -g" \
	    SAN="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all" all
	@PVR_SANITIZE=1 sh tests/run.sh build-san

# libFuzzer harnesses (tests/fuzz/, clang): FUZZ_SECONDS each, seeds first.
FUZZ_SECONDS ?= 60
fuzz:
	@sh scripts/fuzz.sh -t $(FUZZ_SECONDS)
fuzz-smoke:
	@sh scripts/fuzz.sh -t 10

# TSan over the threaded ray caster (pvr-render runs built with clang,
# libomp + Archer, in build-tsan) and valgrind memcheck on the demo render
# from $(BUILD); see scripts/sanitize.sh.
tsan:
	@sh scripts/sanitize.sh tsan
valgrind:
	@$(MAKE) --no-print-directory lib apps
	@sh scripts/sanitize.sh valgrind $(BUILD)

# install / uninstall honour DESTDIR; NOBUILD=1 installs what $(BUILD) holds
# without building (the install test uses it).
install: $(if $(NOBUILD),,lib apps)
	install -d $(DESTDIR)$(PREFIX)/include/pvr $(DESTDIR)$(PREFIX)/lib/pkgconfig $(DESTDIR)$(PREFIX)/bin
	install -m 644 include/pvr/*.h $(DESTDIR)$(PREFIX)/include/pvr/
	install -m 644 $(LIBA) $(DESTDIR)$(PREFIX)/lib/
	install -m 755 $(LIBSO) $(DESTDIR)$(PREFIX)/lib/
	ln -sf libpvr.so.$(VERSION) $(DESTDIR)$(PREFIX)/lib/libpvr.so.$(SOVERSION)
	ln -sf libpvr.so.$(SOVERSION) $(DESTDIR)$(PREFIX)/lib/libpvr.so
	install -m 755 $(APP_BINS) $(DESTDIR)$(PREFIX)/bin/
	sed -e 's|@PREFIX@|$(PREFIX)|' -e 's|@VERSION@|$(VERSION)|' \
	    -e 's|@LIBS_PRIVATE@|$(EXT_LIBS)|' pvr.pc.in > $(DESTDIR)$(PREFIX)/lib/pkgconfig/pvr.pc
uninstall:
	rm -f $(addprefix $(DESTDIR)$(PREFIX)/include/pvr/,$(notdir $(wildcard include/pvr/*.h)))
	-rmdir $(DESTDIR)$(PREFIX)/include/pvr 2>/dev/null
	rm -f $(DESTDIR)$(PREFIX)/lib/libpvr.a $(DESTDIR)$(PREFIX)/lib/libpvr.so \
	    $(DESTDIR)$(PREFIX)/lib/libpvr.so.$(SOVERSION) $(DESTDIR)$(PREFIX)/lib/libpvr.so.$(VERSION) \
	    $(DESTDIR)$(PREFIX)/lib/pkgconfig/pvr.pc $(addprefix $(DESTDIR)$(PREFIX)/bin/,$(APPS))

clean:
	rm -rf $(BUILD) build-san build-tsan build-fuzz

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
