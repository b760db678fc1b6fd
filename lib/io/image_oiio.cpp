// image_oiio.cpp - the C++ side of oiio_shim.h: OpenImageIO 2.4 behind a C
// API. The only C++ file in pvr. Every entry point catches all exceptions
// and retrieves OIIO's error text (global and per-object) so that nothing
// is left pending for OIIO to print.
#include "oiio_shim.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace {

void shim_err(char *buf, size_t len, const std::string &msg)
{
    if (!buf || len == 0) return;
    std::snprintf(buf, len, "%s", msg.c_str());
    // One line: OIIO messages may contain newlines.
    for (char *p = buf; *p; ++p)
        if (*p == '\n' || *p == '\r') *p = ' ';
}

std::string global_error()
{
    std::string e = OIIO::geterror();
    return e.empty() ? std::string("unknown OpenImageIO error") : e;
}

} // namespace

extern "C" int pvri_oiio_write(const char *path, const char *format, int w, int h, int channels,
                               pvri_oiio_pixel ptype, const void *pixels, char *errbuf, size_t errlen)
{
    try {
        if (!path || !pixels || w < 1 || h < 1 || (channels != 3 && channels != 4) ||
            (ptype != PVRI_OIIO_U8 && ptype != PVRI_OIIO_F32)) {
            shim_err(errbuf, errlen, "bad arguments to the image writer");
            return -1;
        }
        std::unique_ptr<OIIO::ImageOutput> out =
            format ? OIIO::ImageOutput::create(format) : OIIO::ImageOutput::create(path);
        if (!out) {
            shim_err(errbuf, errlen, std::string("no writer for this format: ") + global_error());
            return -1;
        }
        OIIO::TypeDesc td = ptype == PVRI_OIIO_U8 ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT;
        OIIO::ImageSpec spec(w, h, channels, td);
        if (channels == 4) {
            spec.alpha_channel = 3;
            if (ptype == PVRI_OIIO_U8) spec.attribute("oiio:UnassociatedAlpha", 1);
        }
        if (!out->open(path, spec)) {
            std::string e = out->geterror();
            shim_err(errbuf, errlen, e.empty() ? global_error() : e);
            return -1;
        }
        bool ok = out->write_image(td, pixels);
        std::string e1 = ok ? std::string() : out->geterror();
        bool closed = out->close();
        std::string e2 = closed ? std::string() : out->geterror();
        if (!ok || !closed) {
            shim_err(errbuf, errlen, !e1.empty() ? e1 : !e2.empty() ? e2 : std::string("write failed"));
            return -1;
        }
        return 0;
    } catch (const std::exception &ex) {
        shim_err(errbuf, errlen, std::string("OpenImageIO exception: ") + ex.what());
    } catch (...) {
        shim_err(errbuf, errlen, "unknown C++ exception in the image writer");
    }
    (void)OIIO::geterror();
    return -1;
}

extern "C" int pvri_oiio_encode(const char *format, int w, int h, int channels, pvri_oiio_pixel ptype,
                                const void *pixels, unsigned char **bytes, size_t *len, char *errbuf,
                                size_t errlen)
{
    unsigned char *res = nullptr;
    try {
        if (!format || !pixels || !bytes || !len || w < 1 || h < 1 || (channels != 3 && channels != 4) ||
            (ptype != PVRI_OIIO_U8 && ptype != PVRI_OIIO_F32)) {
            shim_err(errbuf, errlen, "bad arguments to the image encoder");
            return -1;
        }
        *bytes = nullptr;
        *len = 0;
        std::unique_ptr<OIIO::ImageOutput> out = OIIO::ImageOutput::create(format);
        if (!out) {
            shim_err(errbuf, errlen, std::string("no writer for this format: ") + global_error());
            return -1;
        }
        if (!out->supports("ioproxy")) {
            shim_err(errbuf, errlen, std::string("the ") + format + " writer cannot encode to memory");
            return -1;
        }
        std::vector<unsigned char> buf;
        OIIO::Filesystem::IOVecOutput vec(buf);
        OIIO::TypeDesc td = ptype == PVRI_OIIO_U8 ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT;
        OIIO::ImageSpec spec(w, h, channels, td);
        if (channels == 4) {
            spec.alpha_channel = 3;
            if (ptype == PVRI_OIIO_U8) spec.attribute("oiio:UnassociatedAlpha", 1);
        }
        // The proxy goes in through the config spec (OIIO 2.4's documented
        // way); the name is only a label then.
        OIIO::Filesystem::IOProxy *proxy = &vec;
        spec.attribute("oiio:ioproxy", OIIO::TypeDesc::PTR, &proxy);
        if (!out->open(std::string("memory.") + format, spec)) {
            std::string e = out->geterror();
            shim_err(errbuf, errlen, e.empty() ? global_error() : e);
            return -1;
        }
        bool ok = out->write_image(td, pixels);
        std::string e1 = ok ? std::string() : out->geterror();
        bool closed = out->close();
        std::string e2 = closed ? std::string() : out->geterror();
        if (!ok || !closed) {
            shim_err(errbuf, errlen, !e1.empty() ? e1 : !e2.empty() ? e2 : std::string("encoding failed"));
            return -1;
        }
        if (buf.empty()) {
            shim_err(errbuf, errlen, "the encoder produced no bytes");
            return -1;
        }
        res = static_cast<unsigned char *>(std::malloc(buf.size()));
        if (!res) {
            shim_err(errbuf, errlen, "out of memory");
            return -1;
        }
        std::memcpy(res, buf.data(), buf.size());
        *bytes = res;
        *len = buf.size();
        return 0;
    } catch (const std::exception &ex) {
        shim_err(errbuf, errlen, std::string("OpenImageIO exception: ") + ex.what());
    } catch (...) {
        shim_err(errbuf, errlen, "unknown C++ exception in the image encoder");
    }
    std::free(res);
    (void)OIIO::geterror();
    return -1;
}

extern "C" int pvri_oiio_encode_frames(const char *format, int w, int h, int channels, int n,
                                       const unsigned char *const *frames, int fps, int quality,
                                       unsigned char **bytes, size_t *len, char *errbuf, size_t errlen)
{
    unsigned char *res = nullptr;
    try {
        if (!format || !frames || !bytes || !len || w < 1 || h < 1 || (channels != 3 && channels != 4) || n < 1 ||
            quality < 0 || quality > 100) {
            shim_err(errbuf, errlen, "bad arguments to the image encoder");
            return -1;
        }
        for (int i = 0; i < n; i++)
            if (!frames[i]) {
                shim_err(errbuf, errlen, "bad arguments to the image encoder");
                return -1;
            }
        *bytes = nullptr;
        *len = 0;
        std::unique_ptr<OIIO::ImageOutput> out = OIIO::ImageOutput::create(format);
        if (!out) {
            shim_err(errbuf, errlen, std::string("no writer for this format: ") + global_error());
            return -1;
        }
        if (!out->supports("ioproxy") || (n > 1 && !out->supports("multiimage"))) {
            shim_err(errbuf, errlen, std::string("the ") + format + " writer cannot encode " +
                                         (n > 1 ? "several frames" : "to memory"));
            return -1;
        }
        std::vector<unsigned char> buf;
        OIIO::Filesystem::IOVecOutput vec(buf);
        OIIO::ImageSpec spec(w, h, channels, OIIO::TypeDesc::UINT8);
        if (channels == 4) {
            spec.alpha_channel = 3;
            spec.attribute("oiio:UnassociatedAlpha", 1);
        }
        if (quality > 0) spec.attribute("Compression", std::string("jpeg:") + std::to_string(quality));
        if (n > 1) {
            int rate[2] = {fps > 0 ? fps : 10, 1};
            spec.attribute("FramesPerSecond", OIIO::TypeRational, rate);
            spec.attribute("oiio:Movie", 1);
            spec.attribute("oiio:LoopCount", 0);
        }
        OIIO::Filesystem::IOProxy *proxy = &vec;
        spec.attribute("oiio:ioproxy", OIIO::TypeDesc::PTR, &proxy);
        std::vector<OIIO::ImageSpec> specs((size_t)n, spec);
        bool ok = n > 1 ? out->open(std::string("memory.") + format, n, specs.data())
                        : out->open(std::string("memory.") + format, spec);
        if (!ok) {
            std::string e = out->geterror();
            shim_err(errbuf, errlen, e.empty() ? global_error() : e);
            return -1;
        }
        std::string e1;
        for (int i = 0; i < n && ok; i++) {
            if (i > 0) ok = out->open(std::string("memory.") + format, spec, OIIO::ImageOutput::AppendSubimage);
            if (ok) ok = out->write_image(OIIO::TypeDesc::UINT8, frames[i]);
            if (!ok) e1 = out->geterror();
        }
        bool closed = out->close();
        std::string e2 = closed ? std::string() : out->geterror();
        if (!ok || !closed) {
            shim_err(errbuf, errlen, !e1.empty() ? e1 : !e2.empty() ? e2 : std::string("encoding failed"));
            return -1;
        }
        if (buf.empty()) {
            shim_err(errbuf, errlen, "the encoder produced no bytes");
            return -1;
        }
        res = static_cast<unsigned char *>(std::malloc(buf.size()));
        if (!res) {
            shim_err(errbuf, errlen, "out of memory");
            return -1;
        }
        std::memcpy(res, buf.data(), buf.size());
        *bytes = res;
        *len = buf.size();
        return 0;
    } catch (const std::exception &ex) {
        shim_err(errbuf, errlen, std::string("OpenImageIO exception: ") + ex.what());
    } catch (...) {
        shim_err(errbuf, errlen, "unknown C++ exception in the image encoder");
    }
    std::free(res);
    (void)OIIO::geterror();
    return -1;
}

extern "C" int pvri_oiio_read_rgba(const char *path, int max_side, int *w, int *h, float **pixels,
                                   char *errbuf, size_t errlen)
{
    float *res = nullptr;
    try {
        if (!path || !w || !h || !pixels) {
            shim_err(errbuf, errlen, "bad arguments to the image reader");
            return -1;
        }
        *pixels = nullptr;
        std::unique_ptr<OIIO::ImageInput> in = OIIO::ImageInput::open(path);
        if (!in) {
            shim_err(errbuf, errlen, global_error());
            return -1;
        }
        const OIIO::ImageSpec &spec = in->spec();
        int W = spec.width, H = spec.height, C = spec.nchannels;
        if (W < 1 || H < 1 || C < 1 || W > max_side || H > max_side || spec.depth > 1) {
            char msg[160];
            std::snprintf(msg, sizeof msg, "image is %d x %d x %d with %d channels; want 2-D, 1..%d per side", W,
                          H, spec.depth, C, max_side);
            in->close();
            (void)in->geterror();
            shim_err(errbuf, errlen, msg);
            return -1;
        }
        size_t npx = (size_t)W * (size_t)H;
        std::vector<float> buf(npx * (size_t)C);
        if (!in->read_image(0, 0, 0, C, OIIO::TypeDesc::FLOAT, buf.data())) {
            std::string e = in->geterror();
            in->close();
            shim_err(errbuf, errlen, e.empty() ? std::string("read failed") : e);
            return -1;
        }
        int ach = spec.alpha_channel;
        if (ach < 0 && (C == 2 || C >= 4)) ach = C == 2 ? 1 : 3;
        in->close();
        (void)in->geterror();
        res = static_cast<float *>(std::malloc(npx * 4 * sizeof(float)));
        if (!res) {
            shim_err(errbuf, errlen, "out of memory");
            return -1;
        }
        for (size_t i = 0; i < npx; i++) {
            const float *s = &buf[i * (size_t)C];
            float *d = res + 4 * i;
            if (C < 3) {
                d[0] = d[1] = d[2] = s[0];
            } else {
                d[0] = s[0];
                d[1] = s[1];
                d[2] = s[2];
            }
            d[3] = ach >= 0 && ach < C ? s[ach] : 1.0f;
        }
        *w = W;
        *h = H;
        *pixels = res;
        return 0;
    } catch (const std::exception &ex) {
        shim_err(errbuf, errlen, std::string("OpenImageIO exception: ") + ex.what());
    } catch (...) {
        shim_err(errbuf, errlen, "unknown C++ exception in the image reader");
    }
    std::free(res);
    if (pixels) *pixels = nullptr;
    (void)OIIO::geterror();
    return -1;
}
