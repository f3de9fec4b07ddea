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
    pending_(),
    localCells_(0),
    box_{{{0, 0, 0}}, {{0, 0, 0}}},
    span_{{0, 0, 0}},
    dense_()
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
    pending_.push_back(Entry{idx[0], idx[1], idx[2], cellLabel});
    return true;
}

void UniformLattice::finish()
{
    localCells_ = static_cast<long>(pending_.size());
    if (pending_.empty())
    {
        box_ = IndexBox{{{0, 0, 0}}, {{0, 0, 0}}};
        span_ = {{0, 0, 0}};
        dense_.clear();
        return;
    }
    box_.lo = {{pending_[0].i, pending_[0].j, pending_[0].k}};
    box_.hi = box_.lo;
    for (const Entry& e : pending_)
    {
        const long idx[3] = {e.i, e.j, e.k};
        for (int a = 0; a < 3; ++a)
        {
            if (idx[a] < box_.lo[a]) box_.lo[a] = idx[a];
            if (idx[a] + 1 > box_.hi[a]) box_.hi[a] = idx[a] + 1;
        }
    }
    for (int a = 0; a < 3; ++a) span_[a] = box_.hi[a] - box_.lo[a];
    dense_.assign(span_[0]*span_[1]*span_[2], -1);
    for (const Entry& e : pending_)
    {
        dense_
        [
            ((e.i - box_.lo[0])*span_[1] + (e.j - box_.lo[1]))*span_[2]
          + (e.k - box_.lo[2])
        ] = e.cell;
    }
    std::vector<Entry>().swap(pending_);  // the dense index holds it all now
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
