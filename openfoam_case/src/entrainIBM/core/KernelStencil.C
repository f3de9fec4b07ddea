#include "KernelStencil.H"

#include <cmath>

namespace entrain
{

int appendKernelStencil
(
    const Vec3& X,
    const UniformLattice& lattice,
    const DeltaKernel& kernel,
    std::vector<int>& cells,
    std::vector<double>& weights
)
{
    const double h = lattice.h();
    const int np = kernel.points();
    // first lattice index whose centre can lie within the support
    long i0[3];
    for (int a = 0; a < 3; ++a)
    {
        const double s = (X[a] - lattice.origin()[a])/h - 0.5;
        i0[a] = static_cast<long>(std::floor(s - kernel.halfWidth())) + 1;
    }
    const std::size_t first = weights.size();
    double inFluid = 0, all = 0;
    for (long i = i0[0]; i < i0[0] + np; ++i)
    for (long j = i0[1]; j < i0[1] + np; ++j)
    for (long k = i0[2]; k < i0[2] + np; ++k)
    {
        const Vec3 c = lattice.centre(i, j, k);
        const double w =
            kernel((X.x - c.x)/h)*kernel((X.y - c.y)/h)*kernel((X.z - c.z)/h);
        if (w <= 0) continue;
        all += w;
        if (lattice.beyondWall(i, j, k)) continue;
        inFluid += w;
        const int celli = lattice.cell(i, j, k);
        if (celli < 0) continue;     // another processor's (or missing)
        cells.push_back(celli);
        weights.push_back(w);
    }
    if (inFluid < all)
    {
        for (std::size_t e = first; e < weights.size(); ++e)
        {
            weights[e] /= inFluid;
        }
    }
    return static_cast<int>(weights.size() - first);
}

} // namespace entrain
