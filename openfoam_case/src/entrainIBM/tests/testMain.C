#include "testing.H"

std::string testing::dataDir;

int main(int argc, char** argv)
{
    testing::dataDir = argc > 1 ? argv[1] : "tests/data/wire";
    auto& r = testing::Registry::get();
    int failedTests = 0;
    for (auto& t : r.tests)
    {
        const int before = r.failures;
        t.second();
        const bool ok = r.failures == before;
        failedTests += ok ? 0 : 1;
        std::cout << (ok ? "PASS " : "FAIL ") << t.first << "\n";
    }
    std::cout << (r.tests.size() - failedTests) << " passed, " << failedTests << " failed\n";
    return failedTests ? 1 : 0;
}
