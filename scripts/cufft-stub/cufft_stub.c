/*
 * Stand-in for libcufft.so.11, only so that ASTRA's libastra.so.0 can be
 * loaded where cuFFT 11 is absent.  libastra.so.0 (astra-toolbox 2.5.0) binds
 * exactly these five symbols, all with symbol version "libcufft.so.11"; they
 * are used only by FDK filtering, never by forward projection.  Every call
 * fails with CUFFT_NOT_SUPPORTED (16).
 *
 * Build (the version script gives the symbols the version libastra asks for):
 *   gcc -shared -fPIC -O2 -o libcufft.so.11 cufft_stub.c \
 *       -Wl,-soname,libcufft.so.11 -Wl,--version-script=cufft_stub.map
 */
typedef int cufftHandle;
typedef int cufftResult;
typedef int cufftType;
typedef float cufftReal;
typedef struct { float x, y; } cufftComplex;
typedef void *cudaStream_t;

#define CUFFT_NOT_SUPPORTED ((cufftResult)16)

cufftResult cufftPlan1d(cufftHandle *plan, int nx, cufftType type, int batch)
{
    (void)nx; (void)type; (void)batch;
    if (plan) *plan = 0;
    return CUFFT_NOT_SUPPORTED;
}

cufftResult cufftExecR2C(cufftHandle plan, cufftReal *in, cufftComplex *out)
{
    (void)plan; (void)in; (void)out;
    return CUFFT_NOT_SUPPORTED;
}

cufftResult cufftExecC2R(cufftHandle plan, cufftComplex *in, cufftReal *out)
{
    (void)plan; (void)in; (void)out;
    return CUFFT_NOT_SUPPORTED;
}

cufftResult cufftSetStream(cufftHandle plan, cudaStream_t stream)
{
    (void)plan; (void)stream;
    return CUFFT_NOT_SUPPORTED;
}

cufftResult cufftDestroy(cufftHandle plan)
{
    (void)plan;
    return CUFFT_NOT_SUPPORTED;
}
