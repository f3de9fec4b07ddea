#include "UniformLattice.H"

#include <cmath>
#include <stdexcept>

namespace entrain
{

UniformLattice::UniformLattice
(
    const Vec3& boxMin,
    const Vec3& boxMax,
    double h,
    const std::array<bool, 3>& periodic
)
:
    origin_(boxMin),
    h_(h),
    n_{{0, 0, 0}},
    periodic_(periodic),
    wallBelow_{{false, false, false}},
    wallAbove_{{false, false, false}},
    cells_()
{
    if (!(h > 0))
    {
        throw std::invalid_argument("cellSize: must be positive");
    }
    for (int a = 0; a < 3; ++a)
    {
        const double cells = (boxMax[a] - boxMin[a])/h;
        const long n = std::lround(cells);
        if (n < 1 || std::fabs(cells - n) > 1e-6*std::fmax(1.0, cells))
        {
            throw std::invalid_argument
            (
                "uniformBoxMin/uniformBoxMax: the box must hold a whole "
                "number (>= 1) of cells of size cellSize on every axis"
            );
        }
        n_[a] = n;
    }
}

bool UniformLattice::wrap(long& i, int axis) const
{
    if (periodic_[axis])
    {
        i %= n_[axis];
        if (i < 0) i += n_[axis];
        return true;
    }
    return i >= 0 && i < n_[axis];
}

void UniformLattice::setWalls
(
    const std::array<bool, 3>& below,
    const std::array<bool, 3>& above
)
{
    for (int a = 0; a < 3; ++a)
    {
        wallBelow_[a] = below[a] && !periodic_[a];
        wallAbove_[a] = above[a] && !periodic_[a];
    }
}


bool UniformLattice::beyondWall(long i, long j, long k) const
{
    const long idx[3] = {i, j, k};
    for (int a = 0; a < 3; ++a)
    {
        if ((idx[a] < 0 && wallBelow_[a]) || (idx[a] >= n_[a] && wallAbove_[a]))
        {
            return true;
        }
    }
    return false;
}


std::int64_t UniformLattice::key(long i, long j, long k) const
{
    return (static_cast<std::int64_t>(i)*n_[1] + j)*n_[2] + k;
}

bool UniformLattice::insert(int cellLabel, const Vec3& centre, const Vec3& extent)
{
    const double tol = 1e-6*h_;
    long idx[3];
    for (int a = 0; a < 3; ++a)
    {
        if (std::fabs(extent[a] - h_) > tol) return false;
        const double s = (centre[a] - origin_[a])/h_ - 0.5;
        idx[a] = std::lround(s);
        if (std::fabs(s - idx[a])*h_ > tol) return false;
        if (idx[a] < 0 || idx[a] >= n_[a]) return false;
    }
    cells_[key(idx[0], idx[1], idx[2])] = cellLabel;
    return true;
}

int UniformLattice::cell(long i, long j, long k) const
{
    if (!wrap(i, 0) || !wrap(j, 1) || !wrap(k, 2)) return -1;
    const auto it = cells_.find(key(i, j, k));
    return it == cells_.end() ? -1 : it->second;
}

Vec3 UniformLattice::centre(long i, long j, long k) const
{
    return
    {
        origin_.x + (i + 0.5)*h_,
        origin_.y + (j + 0.5)*h_,
        origin_.z + (k + 0.5)*h_
    };
}

} // namespace entrain
