#include "SphereOwnership.H"

#include <cmath>

namespace entrain
{

SphereOwnership::SphereOwnership
(
    const UniformLattice& lattice,
    const DeltaKernel& kernel,
    std::vector<IndexBox> rankBoxes
)
:
    origin_(lattice.origin()),
    h_(lattice.h()),
    halfWidth_(kernel.halfWidth()),
    points_(kernel.points()),
    n_(lattice.cellsPerAxis()),
    periodic_{{lattice.periodic(0), lattice.periodic(1), lattice.periodic(2)}},
    boxes_(std::move(rankBoxes))
{}


IndexBox SphereOwnership::reach(const Vec3& centre, double reach) const
{
    IndexBox r;
    for (int a = 0; a < 3; ++a)
    {
        const double low = (centre[a] - reach - origin_[a])/h_;
        const double high = (centre[a] + reach - origin_[a])/h_;
        // First stencil index of a point at s cells: floor(s - 1/2 - hw) + 1,
        // the last points - 1 beyond it (ParticleForcing::build); covered
        // cells from floor(low) - 1 to floor(high) + 1. One more cell each
        // way for round-off.
        const long stencilLo = static_cast<long>(std::floor(low - 0.5 - halfWidth_)) + 1;
        const long stencilHi = static_cast<long>(std::floor(high - 0.5 - halfWidth_)) + points_;
        const long coverLo = static_cast<long>(std::floor(low)) - 1;
        const long coverHi = static_cast<long>(std::floor(high)) + 1;
        r.lo[a] = (stencilLo < coverLo ? stencilLo : coverLo) - 1;
        r.hi[a] = (stencilHi > coverHi ? stencilHi : coverHi) + 2;   // exclusive
    }
    return r;
}


void SphereOwnership::sharers
(
    const Vec3& centre,
    double reachDistance,
    std::vector<int>& out
) const
{
    out.clear();
    const IndexBox r = reach(centre, reachDistance);
    for (int rank = 0; rank < ranks(); ++rank)
    {
        const IndexBox& b = boxes_[rank];
        if (b.empty()) continue;
        bool meets = true;
        for (int a = 0; a < 3 && meets; ++a)
        {
            if (periodic_[a])
            {
                if (r.hi[a] - r.lo[a] >= n_[a])
                {
                    continue;      // the reach spans the whole axis
                }
                bool any = false;
                for (long shift = -n_[a]; shift <= n_[a]; shift += n_[a])
                {
                    any = any || (r.lo[a] + shift < b.hi[a] && b.lo[a] < r.hi[a] + shift);
                }
                meets = any;
            }
            else
            {
                meets = r.lo[a] < b.hi[a] && b.lo[a] < r.hi[a];
            }
        }
        if (meets) out.push_back(rank);
    }
}

} // namespace entrain
