#include "ParticleForcing.H"
#include "KernelStencil.H"

#include <cmath>

namespace entrain
{

ParticleForcing::ParticleForcing
(
    const wire::ParticleState& state,
    std::shared_ptr<const SphereMarkers> markers
)
:
    state_(state),
    markers_(std::move(markers)),
    built_(false),
    h3_(0),
    forcing_(markers_->size(), Vec3{0, 0, 0})
{}


bool ParticleForcing::update
(
    const wire::ParticleState& state,
    const UniformLattice& lattice,
    const DeltaKernel& kernel
)
{
    const bool moved =
        norm(state.position - state_.position) > 0
     || state.radius != state_.radius;
    const bool fixed = (state.flags & wire::flagFixed) && built_;
    state_ = state;
    if (built_ && (fixed || !moved))
    {
        return false;
    }
    build(lattice, kernel);
    return true;
}


Vec3 ParticleForcing::desiredVelocity(int l) const
{
    return state_.velocity + cross(state_.angularVelocity, markers_->offsets()[l]);
}


void ParticleForcing::build(const UniformLattice& lattice, const DeltaKernel& kernel)
{
    const double h = lattice.h();
    h3_ = h*h*h;
    const int np = kernel.points();
    const auto& offsets = markers_->offsets();

    start_.assign(1, 0);
    cell_.clear();
    weight_.clear();
    start_.reserve(offsets.size() + 1);
    cell_.reserve(offsets.size()*np*np*np);
    weight_.reserve(offsets.size()*np*np*np);

    for (const Vec3& r : offsets)
    {
        appendKernelStencil(state_.position + r, lattice, kernel, cell_, weight_);
        start_.push_back(static_cast<int>(cell_.size()));
    }

    // Covered cells and their solid fraction
    solidCell_.clear();
    solidAlphaV_.clear();
    solidOffset_.clear();
    const double R = state_.radius;
    long lo[3], hi[3];
    for (int a = 0; a < 3; ++a)
    {
        lo[a] = static_cast<long>(std::floor((state_.position[a] - R - lattice.origin()[a])/h)) - 1;
        hi[a] = static_cast<long>(std::floor((state_.position[a] + R - lattice.origin()[a])/h)) + 1;
    }
    for (long i = lo[0]; i <= hi[0]; ++i)
    for (long j = lo[1]; j <= hi[1]; ++j)
    for (long k = lo[2]; k <= hi[2]; ++k)
    {
        const Vec3 c = lattice.centre(i, j, k);
        double neg = 0, all = 0;
        for (int corner = 0; corner < 8; ++corner)
        {
            const Vec3 p
            {
                c.x + ((corner & 1) ? 0.5 : -0.5)*h,
                c.y + ((corner & 2) ? 0.5 : -0.5)*h,
                c.z + ((corner & 4) ? 0.5 : -0.5)*h
            };
            const double phi = norm(p - state_.position) - R;
            all += std::fabs(phi);
            if (phi < 0) neg -= phi;
        }
        const double alpha = all > 0 ? neg/all : 1.0;
        if (alpha <= 0 || lattice.beyondWall(i, j, k)) continue;
        const int celli = lattice.cell(i, j, k);
        if (celli < 0) continue;
        solidCell_.push_back(celli);
        solidAlphaV_.push_back(alpha*h3_);
        solidOffset_.push_back(c - state_.position);
    }
    built_ = true;
}


double ParticleForcing::localWeightSum() const
{
    double s = 0;
    for (double w : weight_) s += w;
    return s;
}


double ParticleForcing::localSolidVolume() const
{
    double s = 0;
    for (double v : solidAlphaV_) s += v;
    return s;
}


void ParticleForcing::interpolate(const Vec3* field, Vec3* out) const
{
    const int n = markerCount();
    for (int l = 0; l < n; ++l)
    {
        Vec3 u{0, 0, 0};
        for (int e = start_[l]; e < start_[l + 1]; ++e)
        {
            u += weight_[e]*field[cell_[e]];
        }
        out[l] += u;
    }
}


void ParticleForcing::spread(const Vec3* markerForce, double scale, Vec3* field) const
{
    const int n = markerCount();
    const double c = scale*markers_->markerVolume()/h3_;
    for (int l = 0; l < n; ++l)
    {
        const Vec3 f = c*markerForce[l];
        for (int e = start_[l]; e < start_[l + 1]; ++e)
        {
            field[cell_[e]] += weight_[e]*f;
        }
    }
}


void ParticleForcing::clear(Vec3* field) const
{
    for (int celli : cell_) field[celli] = Vec3{0, 0, 0};
}


void ParticleForcing::solidMomentum(const Vec3* U, Vec3& linear, Vec3& angular) const
{
    linear = Vec3{0, 0, 0};
    angular = Vec3{0, 0, 0};
    for (std::size_t e = 0; e < solidCell_.size(); ++e)
    {
        const Vec3 m = solidAlphaV_[e]*U[solidCell_[e]];
        linear += m;
        angular += cross(solidOffset_[e], m);
    }
}


void ParticleForcing::addSolidFraction(double* alpha) const
{
    for (std::size_t e = 0; e < solidCell_.size(); ++e)
    {
        alpha[solidCell_[e]] += solidAlphaV_[e]/h3_;
    }
}


void ParticleForcing::imposeRigidMotion(Vec3* U) const
{
    for (std::size_t e = 0; e < solidCell_.size(); ++e)
    {
        const double alpha = solidAlphaV_[e]/h3_;
        const Vec3 rigid = state_.velocity + cross(state_.angularVelocity, solidOffset_[e]);
        Vec3& u = U[solidCell_[e]];
        u = alpha*rigid + (1.0 - alpha)*u;
    }
}


void ParticleForcing::forcingSums(Vec3& force, Vec3& torque) const
{
    force = Vec3{0, 0, 0};
    torque = Vec3{0, 0, 0};
    const double dV = markers_->markerVolume();
    const auto& r = markers_->offsets();
    for (std::size_t l = 0; l < forcing_.size(); ++l)
    {
        force += dV*forcing_[l];
        torque += dV*cross(r[l], forcing_[l]);
    }
}

} // namespace entrain
