#include "PointProbe.H"
#include "KernelStencil.H"

#include <cmath>
#include <limits>

namespace entrain
{

PointProbe::PointProbe()
:
    inDomain_(false)
{}


void PointProbe::build
(
    const Vec3& X,
    const UniformLattice& lattice,
    const DeltaKernel& kernel,
    const Domain& domain
)
{
    inDomain_ = true;
    for (int a = 0; a < 3; ++a)
    {
        if (!domain.periodic[a] && !(X[a] >= domain.min[a] && X[a] <= domain.max[a]))
        {
            inDomain_ = false;
        }
    }
    cell_.clear();
    weight_.clear();
    if (inDomain_)
    {
        appendKernelStencil(X, lattice, kernel, cell_, weight_);
    }
}


void PointProbe::partialSums(const Vec3* field, Vec3& weighted, double& weight) const
{
    weighted = Vec3{0, 0, 0};
    weight = 0;
    for (std::size_t e = 0; e < cell_.size(); ++e)
    {
        weighted += weight_[e]*field[cell_[e]];
        weight += weight_[e];
    }
}


Vec3 PointProbe::fromSums(const Vec3& weighted, double weight)
{
    if (!(std::fabs(weight - 1.0) <= 1e-8))
    {
        const double nan = std::numeric_limits<double>::quiet_NaN();
        return Vec3{nan, nan, nan};
    }
    return weighted;
}

} // namespace entrain
