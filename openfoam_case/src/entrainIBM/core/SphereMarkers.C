#include "SphereMarkers.H"

#include <cmath>
#include <stdexcept>

namespace entrain
{

namespace
{
const double pi = 3.14159265358979323846;
}

int SphereMarkers::count(double radius, double cellSize, double retraction)
{
    const double dm = 2.0*radius - 2.0*retraction*cellSize;
    const double n = std::round(pi*(dm/cellSize)*(dm/cellSize));
    return n < 1 ? 1 : static_cast<int>(n);
}

SphereMarkers::SphereMarkers(double radius, double cellSize, double retraction)
:
    shellRadius_(radius - retraction*cellSize),
    markerVolume_(0),
    offsets_()
{
    if (!(radius > 0) || !(cellSize > 0) || shellRadius_ <= 0)
    {
        throw std::invalid_argument
        (
            "SphereMarkers: radius and cell size must be positive and the "
            "retracted shell radius (radius - retraction*cellSize) too"
        );
    }
    const int n = count(radius, cellSize, retraction);
    const double golden = pi*(3.0 - std::sqrt(5.0));
    offsets_.reserve(n);
    for (int i = 0; i < n; ++i)
    {
        const double z = 1.0 - (2.0*i + 1.0)/n;
        const double rho = std::sqrt(std::fmax(0.0, 1.0 - z*z));
        const double phi = golden*i;
        offsets_.push_back
        (
            shellRadius_*Vec3{rho*std::cos(phi), rho*std::sin(phi), z}
        );
    }
    const double rm = shellRadius_;
    markerVolume_ = pi*cellSize*(4.0*rm*rm + cellSize*cellSize/3.0)/n;
}

} // namespace entrain
