# Plain C++ unit tests of the OpenFOAM-free parts of entrainIBM.
# make BIN=<dir>      builds <dir>/entrainIBM-tests
# make run BIN=<dir>  builds and runs it against tests/data/wire
BIN ?= ../../../../build/bin
SRC := ..
CXXFLAGS ?= -std=c++11 -O2 -Wall -Wextra
SOURCES := testMain.C testWire.C testKernel.C testMarkers.C testLattice.C \
    $(SRC)/core/DeltaKernel.C $(SRC)/core/SphereMarkers.C \
    $(SRC)/core/UniformLattice.C $(SRC)/core/ParticleForcing.C \
    $(SRC)/wire/WireFormat.C $(SRC)/exchange/ExchangeClient.C
DATA ?= $(abspath ../../../../tests/data/wire)

$(BIN)/entrainIBM-tests: $(SOURCES) $(wildcard $(SRC)/*/*.H) testing.H
	@mkdir -p $(BIN)
	$(CXX) $(CXXFLAGS) -I$(SRC) -o $@ $(SOURCES)

run: $(BIN)/entrainIBM-tests
	$(BIN)/entrainIBM-tests $(DATA)

.PHONY: run
