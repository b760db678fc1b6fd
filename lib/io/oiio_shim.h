/*
 * oiio_shim.h - the C face of image_oiio.cpp, pvr's only C++ file: a thin
 * wrapper over OpenImageIO 2.4 (not installed).
 *
 * Every function returns 0 on success, -1 on failure with a one-line
 * message in errbuf (always NUL-terminated when errlen > 0). No C++
 * exception crosses this boundary and nothing is printed: OIIO's pending
 * error text is always retrieved (so OIIO does not print it at exit).
 */
#ifndef PVRI_OIIO_SHIM_H
#define PVRI_OIIO_SHIM_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum pvri_oiio_pixel { PVRI_OIIO_U8 = 0, PVRI_OIIO_F32 = 1 } pvri_oiio_pixel;

/*
 * Writes w x h pixels of `channels` (3 = RGB, 4 = RGBA) interleaved values
 * of type ptype, rows top to bottom, to path. The file format comes from
 * format ("png", "openexr", ...) when non-NULL, else from path's
 * extension. Float data is stored as 32-bit float where the format can.
 * RGBA data is written as given: OIIO is told the alpha is unassociated
 * for 8-bit data (so it does not divide colour by alpha), and associated
 * (premultiplied) for float data.
 */
int pvri_oiio_write(const char *path, const char *format, int w, int h, int channels,
                    pvri_oiio_pixel ptype, const void *pixels, char *errbuf, size_t errlen);

/*
 * As pvri_oiio_write, but encodes into memory (OIIO's IOVecOutput proxy;
 * format is required): on success *bytes is a malloc'd buffer of *len
 * bytes holding the whole file, which the caller writes (and checks)
 * itself and frees with free(). Encoding in memory means the caller sees
 * every write(2) error (ENOSPC, EFBIG) instead of a writer that swallows
 * a failed flush (OIIO's PNG writer does).
 */
int pvri_oiio_encode(const char *format, int w, int h, int channels, pvri_oiio_pixel ptype,
                     const void *pixels, unsigned char **bytes, size_t *len, char *errbuf, size_t errlen);

/*
 * Encodes n >= 1 frames of w x h 8-bit pixels (`channels` 3 or 4; 4 as
 * straight, unassociated alpha) into memory as one file of `format`:
 * "jpeg" (quality 1..100, 0 = 90; 3 channels), "png" (one frame), "gif"
 * (3 channels; n frames as an animation at fps frames per second, looping
 * forever). Result as for pvri_oiio_encode.
 */
int pvri_oiio_encode_frames(const char *format, int w, int h, int channels, int n,
                            const unsigned char *const *frames, int fps, int quality,
                            unsigned char **bytes, size_t *len, char *errbuf, size_t errlen);

/*
 * Reads the first subimage of path as float RGBA (premultiplied, as OIIO
 * delivers it): grey is replicated, a missing alpha is 1. On success
 * *pixels is a malloc'd w*h*4 floats the caller frees with free().
 * Images wider or taller than max_side are refused before allocation.
 */
int pvri_oiio_read_rgba(const char *path, int max_side, int *w, int *h, float **pixels,
                        char *errbuf, size_t errlen);

#ifdef __cplusplus
}
#endif
#endif
