/*---------------------------------------------------------------------------*\
Class
    entrain::DeltaKernel

Description
    Regularised delta kernels of the immersed boundary method, in cell
    widths: Roma, Orlandi & Kassinos (1999) 3-point (support +-1.5 cells) and
    Peskin's 4-point cosine-free kernel (support +-2 cells). Both satisfy the
    discrete partition of unity and zero first moment on a uniform lattice.

SourceFiles
    DeltaKernel.C
\*---------------------------------------------------------------------------*/
#ifndef entrain_DeltaKernel_H
#define entrain_DeltaKernel_H

#include <string>

namespace entrain
{

class DeltaKernel
{
public:
    enum class Type { roma3, peskin4 };

    explicit DeltaKernel(Type type);

    //- Parse "roma3" | "peskin4"; throws std::invalid_argument otherwise
    static DeltaKernel fromName(const std::string& name);

    //- phi(r), r in cell widths
    double operator()(double r) const;

    //- Half-width of the support, in cells (1.5 or 2)
    double halfWidth() const;

    //- Number of lattice points per direction the support can touch (3 or 4)
    int points() const;

    Type type() const { return type_; }
    std::string name() const;

private:
    Type type_;
};

} // namespace entrain

#endif
