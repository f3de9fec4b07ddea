/*---------------------------------------------------------------------------*\
Function
    entrain::appendKernelStencil

Description
    The delta-kernel stencil of one point X on the uniform lattice, as every
    interpolation of the library makes it (the markers' and the probes'):
    the lattice points within the kernel's support, weight
    phi((X - x_c)/h) per axis, multiplied. Points beyond a wall hold no
    fluid: they are dropped and the remaining weights renormalised. Points
    missing for any other reason (another processor's cells, or no uniform
    cell there) keep their share, so that the sum of the weights over all
    processors is one exactly when the whole stencil was found.

    Appends the local cells and their weights; returns the number appended.

SourceFiles
    KernelStencil.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_KernelStencil_H
#define entrain_KernelStencil_H

#include "DeltaKernel.H"
#include "UniformLattice.H"
#include "Vec3.H"

#include <vector>

namespace entrain
{

int appendKernelStencil
(
    const Vec3& X,
    const UniformLattice& lattice,
    const DeltaKernel& kernel,
    std::vector<int>& cells,
    std::vector<double>& weights
);

} // namespace entrain

#endif
