// A minimal test harness: CHECK records failures, main reports them.
#ifndef entrain_testing_H
#define entrain_testing_H

#include <cmath>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

namespace testing
{
struct Registry
{
    std::vector<std::pair<std::string, std::function<void()>>> tests;
    int failures = 0;
    static Registry& get() { static Registry r; return r; }
};

struct Register
{
    Register(const char* name, std::function<void()> f)
    {
        Registry::get().tests.emplace_back(name, f);
    }
};

extern std::string dataDir;
}

#define TEST(name) \
    static void name(); \
    static testing::Register reg_##name(#name, name); \
    static void name()

#define CHECK(cond) \
    do { if (!(cond)) { ++testing::Registry::get().failures; \
        std::cerr << __FILE__ << ":" << __LINE__ << ": CHECK failed: " #cond "\n"; } } while (0)

#define CHECK_NEAR(a, b, tol) \
    do { const double a_ = (a), b_ = (b); if (!(std::fabs(a_ - b_) <= (tol))) { \
        ++testing::Registry::get().failures; \
        std::cerr << __FILE__ << ":" << __LINE__ << ": " #a " = " << a_ << ", " #b " = " << b_ \
                  << ", tolerance " << (tol) << "\n"; } } while (0)

#endif
