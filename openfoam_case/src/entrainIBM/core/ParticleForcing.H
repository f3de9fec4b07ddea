/*---------------------------------------------------------------------------*\
Class
    entrain::ParticleForcing

Description
    Direct forcing of one sphere on the uniform lattice: its Lagrangian
    markers, their kernel stencils (local cells only; weights sum to one over
    all processors), the cells the sphere covers with their solid fraction
    (level-set estimate from the 8 cell corners, Kempe & Froehlich 2012), and
    the Lagrangian forcing F_l (kinematic, m/s^2), which persists from one
    corrector and one time step to the next. Fields are passed as plain
    arrays of Vec3 indexed by local cell label.

    Stencils are rebuilt when the sphere moves; a FIXED sphere builds them
    once. Interpolation and spreading cost O(markers x stencil), the solid
    fraction O(cells covered): nothing scans the mesh.

SourceFiles
    ParticleForcing.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_ParticleForcing_H
#define entrain_ParticleForcing_H

#include "DeltaKernel.H"
#include "SphereMarkers.H"
#include "UniformLattice.H"
#include "../wire/WireFormat.H"

#include <memory>
#include <vector>

namespace entrain
{

class ParticleForcing
{
public:
    ParticleForcing
    (
        const wire::ParticleState& state,
        std::shared_ptr<const SphereMarkers> markers
    );

    //- Take the new state; rebuild stencils if the sphere moved (or first
    //  time). Returns true when the stencils were rebuilt.
    bool update
    (
        const wire::ParticleState& state,
        const UniformLattice& lattice,
        const DeltaKernel& kernel
    );

    const wire::ParticleState& state() const { return state_; }
    int markerCount() const { return markers_->size(); }
    double markerVolume() const { return markers_->markerVolume(); }
    const std::vector<Vec3>& markerOffsets() const { return markers_->offsets(); }

    //- Rigid-body velocity at marker l
    Vec3 desiredVelocity(int l) const;

    //- Sum over local stencil weights (all markers); sums to markerCount()
    //  over all processors when every stencil lies in the uniform box
    double localWeightSum() const;

    //- Local part of sum(alpha V) over covered cells
    double localSolidVolume() const;

    //- out[l] += sum over local stencil cells of w * field[cell]
    void interpolate(const Vec3* field, Vec3* out) const;

    //- field[cell] += scale * sum_l w F_l dV / h^3 over local stencil cells
    void spread(const Vec3* markerForce, double scale, Vec3* field) const;

    //- field[cell] = 0 over local stencil cells
    void clear(Vec3* field) const;

    //- Local parts of int alpha u dV and int alpha (x - x_p) x u dV
    void solidMomentum(const Vec3* U, Vec3& linear, Vec3& angular) const;

    //- alpha[cell] += the fraction of each local covered cell inside the
    //  sphere
    void addSolidFraction(double* alpha) const;

    //- Blend the rigid-body velocity into covered cells,
    //  U = alpha u_rigid + (1 - alpha) U: the fluid inside a sphere moves
    //  with it (used for the initial condition)
    void imposeRigidMotion(Vec3* U) const;

    //- The Lagrangian forcing of each marker (kinematic, m/s^2)
    std::vector<Vec3>& forcing() { return forcing_; }
    const std::vector<Vec3>& forcing() const { return forcing_; }

    //- sum_l F_l dV and sum_l r_l x F_l dV (kinematic)
    void forcingSums(Vec3& force, Vec3& torque) const;

private:
    void build(const UniformLattice& lattice, const DeltaKernel& kernel);

    wire::ParticleState state_;
    std::shared_ptr<const SphereMarkers> markers_;
    bool built_;
    double h3_;

    // CSR stencils: marker l uses entries [start_[l], start_[l+1])
    std::vector<int> start_;
    std::vector<int> cell_;
    std::vector<double> weight_;

    // Covered cells
    std::vector<int> solidCell_;
    std::vector<double> solidAlphaV_;
    std::vector<Vec3> solidOffset_;

    std::vector<Vec3> forcing_;
};

} // namespace entrain

#endif
