// Discrete moments of the delta kernels (Roma et al. 1999; Peskin 2002)
#include "testing.H"
#include "core/DeltaKernel.H"

using namespace entrain;

static void checkMoments(const DeltaKernel& k)
{
    // For any shift s of the marker against the lattice:
    // sum_i phi(i - s) = 1 and sum_i (i - s) phi(i - s) = 0 (to round-off).
    for (int n = 0; n <= 40; ++n)
    {
        const double s = n/40.0;
        double m0 = 0, m1 = 0;
        for (int i = -4; i <= 4; ++i)
        {
            m0 += k(i - s);
            m1 += (i - s)*k(i - s);
        }
        CHECK_NEAR(m0, 1.0, 1e-12);
        CHECK_NEAR(m1, 0.0, 1e-12);
    }
    CHECK(k(k.halfWidth()) == 0.0 || std::fabs(k(k.halfWidth())) < 1e-15);
    CHECK(k(k.halfWidth() + 0.01) == 0.0);
    CHECK(k(0.3) == k(-0.3));
}

TEST(kernel_roma3_moments)
{
    const DeltaKernel k = DeltaKernel::fromName("roma3");
    checkMoments(k);
    CHECK_NEAR(k(0.0), 2.0/3.0, 1e-15);   // (1 + sqrt(1))/3
    CHECK(k.points() == 3);
}

TEST(kernel_peskin4_moments)
{
    const DeltaKernel k = DeltaKernel::fromName("peskin4");
    checkMoments(k);
    CHECK_NEAR(k(0.0), 0.5, 1e-15);       // (3 + 1)/8
    // Peskin's extra condition: sum over even = sum over odd = 1/2
    double even = 0;
    for (int i = -4; i <= 4; i += 2) even += k(i - 0.37);
    CHECK_NEAR(even, 0.5, 1e-12);
}

TEST(kernel_unknown_name_is_refused)
{
    bool threw = false;
    try { DeltaKernel::fromName("gauss"); }
    catch (const std::invalid_argument& e)
    {
        threw = std::string(e.what()).find("accepted: roma3, peskin4") != std::string::npos;
    }
    CHECK(threw);
}
