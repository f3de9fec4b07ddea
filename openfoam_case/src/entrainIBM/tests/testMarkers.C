// Marker distribution on the sphere
#include "testing.H"
#include "core/SphereMarkers.H"

#include <algorithm>
#include <limits>

using namespace entrain;

TEST(markers_count_radius_volume)
{
    const double R = 0.5, h = 1.0/16, r = 0.3;
    const SphereMarkers m(R, h, r);
    // N = round(pi ((D - 2 r h)/h)^2) = round(pi * 15.4^2) = 745
    CHECK(m.size() == 745);
    CHECK(SphereMarkers::count(R, h, r) == 745);
    for (const Vec3& x : m.offsets())
    {
        CHECK_NEAR(norm(x), R - r*h, 1e-12);
    }
    // Marker volumes add up to the shell of thickness h around the markers
    const double rm = R - r*h;
    const double shell = 4.0/3.0*3.14159265358979323846*(std::pow(rm + h/2, 3) - std::pow(rm - h/2, 3));
    CHECK_NEAR(m.size()*m.markerVolume(), shell, 1e-12*shell);
    // ... which is close to h^3 each
    CHECK_NEAR(m.markerVolume()/(h*h*h), 1.0, 0.05);
}

TEST(markers_nearly_uniform)
{
    const SphereMarkers m(0.5, 1.0/12, 0.3);
    const auto& x = m.offsets();
    double sum = 0, lo = std::numeric_limits<double>::max(), hi = 0;
    Vec3 centroid{0, 0, 0};
    for (std::size_t i = 0; i < x.size(); ++i)
    {
        double d = std::numeric_limits<double>::max();
        for (std::size_t j = 0; j < x.size(); ++j)
        {
            if (i != j) d = std::min(d, norm(x[i] - x[j]));
        }
        sum += d; lo = std::min(lo, d); hi = std::max(hi, d);
        centroid += (1.0/x.size())*x[i];
    }
    const double mean = sum/x.size();
    // Nearest-neighbour spacing about one cell, spread within +-40 %
    CHECK_NEAR(mean*12, 1.0, 0.15);
    CHECK(lo > 0.6*mean);
    CHECK(hi < 1.4*mean);
    CHECK(norm(centroid) < 1e-3*0.5);
}
