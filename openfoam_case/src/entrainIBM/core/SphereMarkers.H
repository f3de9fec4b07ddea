/*---------------------------------------------------------------------------*\
Class
    entrain::SphereMarkers

Description
    Lagrangian markers spread nearly uniformly over a sphere's surface
    (Fibonacci lattice), on a shell retracted inward by `retraction` cells
    (Breugem 2012). Count N = round(pi ((D - 2 r h)/h)^2), so that the
    spacing is about one cell; each marker carries the volume
    dV = pi h (4 Rm^2 + h^2/3) / N of a shell one cell thick.
    workflow/derived.py uses the same count formula.

SourceFiles
    SphereMarkers.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_SphereMarkers_H
#define entrain_SphereMarkers_H

#include "Vec3.H"

#include <vector>

namespace entrain
{

class SphereMarkers
{
public:
    //- Markers of a sphere of radius R on a lattice of cell size h
    SphereMarkers(double radius, double cellSize, double retraction);

    //- Number of markers for these parameters (no construction)
    static int count(double radius, double cellSize, double retraction);

    //- Offsets of the markers from the sphere centre
    const std::vector<Vec3>& offsets() const { return offsets_; }

    //- Volume carried by each marker, m^3
    double markerVolume() const { return markerVolume_; }

    //- Radius of the marker shell
    double shellRadius() const { return shellRadius_; }

    int size() const { return static_cast<int>(offsets_.size()); }

private:
    double shellRadius_;
    double markerVolume_;
    std::vector<Vec3> offsets_;
};

} // namespace entrain

#endif
