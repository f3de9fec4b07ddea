# Plain C++ unit tests of the OpenFOAM-free parts of entrainIBM, and the
# wire-format verdict driver of the differential tests (tests/test_fuzz_wire.py).
# make BIN=<dir>      builds <dir>/entrainIBM-tests and <dir>/wireVerdict
# make run BIN=<dir>  builds both and runs the tests against tests/data/wire
BIN ?= ../../../../build/bin
SRC := ..
CXXFLAGS ?= -std=c++11 -O2 -Wall -Wextra
LDLIBS := -lcrypto -pthread
SOURCES := testMain.C testRestartState.C testWire.C testExchange.C testKernel.C testMarkers.C testLattice.C testPhaseTimes.C testProbe.C \
    testFormulas.C testStepProtocol.C \
    testOwnership.C testSphereSet.C \
    $(SRC)/core/DeltaKernel.C $(SRC)/core/SphereMarkers.C \
    $(SRC)/core/UniformLattice.C $(SRC)/core/KernelStencil.C $(SRC)/core/ParticleForcing.C \
    $(SRC)/core/PointProbe.C $(SRC)/core/SphereOwnership.C $(SRC)/core/SphereSet.C $(SRC)/core/RestartState.C \
    $(SRC)/core/StepProtocol.C \
    $(SRC)/wire/WireFormat.C $(SRC)/exchange/ExchangeClient.C
DATA ?= $(abspath ../../../../tests/data/wire)

all: $(BIN)/entrainIBM-tests $(BIN)/wireVerdict

$(BIN)/entrainIBM-tests: $(SOURCES) $(wildcard $(SRC)/*/*.H) testing.H StandInRanks.H
	@mkdir -p $(BIN)
	$(CXX) $(CXXFLAGS) -pthread -I$(SRC) -o $@ $(SOURCES) $(LDLIBS)

$(BIN)/wireVerdict: wireVerdict.C $(SRC)/wire/WireFormat.C $(SRC)/wire/WireFormat.H
	@mkdir -p $(BIN)
	$(CXX) $(CXXFLAGS) -I$(SRC) -o $@ wireVerdict.C $(SRC)/wire/WireFormat.C

run: all
	$(BIN)/entrainIBM-tests $(DATA)

.PHONY: all run
