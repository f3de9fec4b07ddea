// wireVerdict FILE...: the C++ decoder's verdict on each file as one whole
// message, one line per file ("ok" or the first failing check of
// docs/wire-format.md, "Verdicts"). The differential tests
// (tests/test_fuzz_wire.py) compare it with the Python codec (workflow/exchange, under
// the venv's and Debian's python3).
#include "wire/WireFormat.H"

#include <fstream>
#include <iostream>
#include <iterator>

int main(int argc, char** argv)
{
    for (int i = 1; i < argc; ++i)
    {
        std::ifstream f(argv[i], std::ios::binary);
        if (!f)
        {
            std::cerr << "wireVerdict: cannot read " << argv[i] << "\n";
            return 2;
        }
        const entrain::wire::Bytes bytes
        (
            (std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>()
        );
        std::cout << entrain::wire::verdict(bytes.data(), bytes.size()) << "\n";
    }
    return 0;
}
