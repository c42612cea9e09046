/* Frame-accurate random access to a video file through the system FFmpeg (libavformat/libavcodec),
 * for the places where seek latency matters (the app's scrubbing, `aviary bench --seeks`).
 *
 * OpenCV's VideoCapture seeks to the keyframe before *target - 16* and then decodes every frame on
 * the way; this seeks to the keyframe at or before the target and, on the way to it, lets the
 * decoder drop frames nothing refers to (AVDISCARD_NONREF) whose time lies before the target. Frames
 * are numbered as OpenCV numbers them (the n-th decoded frame from the start is frame n) and
 * converted to packed BGR with the same swscale settings (bicubic), so both give the same pixels.
 *
 * avf_read_grey gives the frame as 8-bit grey instead (the luma plane, expanded from limited range),
 * for the batch pipeline, which works on grey only.
 *
 * The Rust side (src/video/ffmpeg.rs) owns one handle per source and calls it from one thread. */
#define _POSIX_C_SOURCE 200809L
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/pixdesc.h>
#include <libswscale/swscale.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define AVF_ERR_LEN 512
/* Forward jumps up to this many frames decode through instead of seeking. */
#define AVF_FORWARD_LIMIT 12
/* Decode errors tolerated within one read before giving up on the frame. */
#define AVF_MAX_ERRORS 64

typedef struct AvfVideo {
    char *path;
    AVFormatContext *fmt;
    AVCodecContext *dec;
    struct SwsContext *sws;
    struct SwsContext *sws_grey; /* fallback for pixel formats without an 8-bit luma plane */
    AVPacket *pkt;
    AVFrame *frame;
    int stream;
    int threads;
    double frame_dur_tb; /* one frame in stream time-base units */
    int64_t first_pts;
    int64_t frame_count;
    double fps;
    int width, height;
    int eof_sent;
    /* Seeking only: once the packet of this time stamp is sent, drain the decoder instead of
     * feeding the packets its reordering would wait for (AV_NOPTS_VALUE: off). */
    int64_t drain_after_pts;
    int64_t half_frame_tb;
    int drained;           /* the decoder was drained early: the next read seeks */
    int last_was_seek;     /* the previous read seeked (the caller is scrubbing, not playing) */
    int64_t next_index;    /* index of the frame the decoder returns next (-1: unknown, after a seek) */
    int64_t current_index; /* index of the frame held in `frame` (-1: none) */
    int64_t decoded;       /* frames the decoder returned during the last read */
    int64_t seeks;         /* container seeks during the last read */
    char err[AVF_ERR_LEN];
} AvfVideo;

typedef struct AvfInfo {
    int64_t frame_count;
    double fps;
    int32_t width;
    int32_t height;
} AvfInfo;

static void set_err(AvfVideo *v, const char *what, int code) {
    char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
    if (code != 0) {
        av_strerror(code, buf, sizeof buf);
        snprintf(v->err, AVF_ERR_LEN, "%s: %s", what, buf);
    } else {
        snprintf(v->err, AVF_ERR_LEN, "%s", what);
    }
}

static void close_streams(AvfVideo *v) {
    if (v->dec) avcodec_free_context(&v->dec);
    if (v->fmt) avformat_close_input(&v->fmt);
}

/* Opens the container and the decoder; 0 or a negative code with v->err set. */
static int open_streams(AvfVideo *v) {
    int r = avformat_open_input(&v->fmt, v->path, NULL, NULL);
    if (r < 0) {
        set_err(v, "cannot be opened as a video", r);
        return r;
    }
    r = avformat_find_stream_info(v->fmt, NULL);
    if (r < 0) {
        set_err(v, "cannot read the stream information", r);
        return r;
    }
    const AVCodec *codec = NULL;
    r = av_find_best_stream(v->fmt, AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
    if (r < 0 || !codec) {
        set_err(v, "holds no decodable video stream", r < 0 ? r : 0);
        return r < 0 ? r : AVERROR_DECODER_NOT_FOUND;
    }
    v->stream = r;
    AVStream *st = v->fmt->streams[v->stream];
    v->dec = avcodec_alloc_context3(codec);
    if (!v->dec) {
        set_err(v, "out of memory", 0);
        return AVERROR(ENOMEM);
    }
    r = avcodec_parameters_to_context(v->dec, st->codecpar);
    if (r < 0) {
        set_err(v, "cannot set up the decoder", r);
        return r;
    }
    v->dec->thread_count = v->threads;
    v->dec->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
    r = avcodec_open2(v->dec, codec, NULL);
    if (r < 0) {
        set_err(v, "cannot open the decoder", r);
        return r;
    }
    v->eof_sent = 0;
    v->drained = 0;
    v->drain_after_pts = AV_NOPTS_VALUE;
    v->next_index = 0;
    v->current_index = -1;
    return 0;
}

/* The next frame out of the decoder into v->frame: 0, AVERROR_EOF at the end, or an error. */
static int decode_next(AvfVideo *v, int64_t skip_before_pts, int *errors) {
    for (;;) {
        int r = avcodec_receive_frame(v->dec, v->frame);
        if (r == 0) {
            v->decoded++;
            return 0;
        }
        if (r == AVERROR_EOF) return r;
        if (r != AVERROR(EAGAIN)) {
            if (++*errors > AVF_MAX_ERRORS) return r;
            continue;
        }
        if (v->eof_sent) return AVERROR_EOF;
        for (;;) {
            r = av_read_frame(v->fmt, v->pkt);
            if (r < 0) {
                avcodec_send_packet(v->dec, NULL);
                v->eof_sent = 1;
                break;
            }
            if (v->pkt->stream_index != v->stream) {
                av_packet_unref(v->pkt);
                continue;
            }
            int skippable = skip_before_pts != AV_NOPTS_VALUE && v->pkt->pts != AV_NOPTS_VALUE &&
                            v->pkt->pts < skip_before_pts;
            v->dec->skip_frame = skippable ? AVDISCARD_NONREF : AVDISCARD_DEFAULT;
            int drain = v->drain_after_pts != AV_NOPTS_VALUE && v->pkt->pts != AV_NOPTS_VALUE &&
                        llabs(v->pkt->pts - v->drain_after_pts) <= v->half_frame_tb;
            r = avcodec_send_packet(v->dec, v->pkt);
            av_packet_unref(v->pkt);
            if (r < 0 && r != AVERROR(EAGAIN)) {
                if (++*errors > AVF_MAX_ERRORS) return r;
                continue; /* a damaged packet: go on with the next one */
            }
            if (drain) {
                /* Everything the target refers to precedes it in decoding order. */
                avcodec_send_packet(v->dec, NULL);
                v->eof_sent = 1;
                v->drained = 1;
            }
            break;
        }
    }
}

static int64_t frame_pts(const AVFrame *f) {
    return f->best_effort_timestamp != AV_NOPTS_VALUE ? f->best_effort_timestamp : f->pts;
}

/* The index of the frame in v->frame: from its time stamp, or counted when it has none. */
static int64_t index_of_frame(AvfVideo *v) {
    int64_t pts = frame_pts(v->frame);
    if (pts == AV_NOPTS_VALUE || v->frame_dur_tb <= 0) return v->next_index;
    return (int64_t)llround((double)(pts - v->first_pts) / v->frame_dur_tb);
}

static int64_t pts_of_index(AvfVideo *v, int64_t index) {
    return v->first_pts + (int64_t)llround((double)index * v->frame_dur_tb);
}

void avf_close(AvfVideo *v) {
    if (!v) return;
    close_streams(v);
    if (v->sws) sws_freeContext(v->sws);
    if (v->sws_grey) sws_freeContext(v->sws_grey);
    if (v->pkt) av_packet_free(&v->pkt);
    if (v->frame) av_frame_free(&v->frame);
    free(v->path);
    free(v);
}

const char *avf_error(const AvfVideo *v) { return v ? v->err : "no video"; }

/* Opens `path`; on failure returns NULL and writes the reason into err (err_len bytes). */
AvfVideo *avf_open(const char *path, int threads, char *err, size_t err_len) {
    av_log_set_level(AV_LOG_QUIET);
    AvfVideo *v = calloc(1, sizeof *v);
    if (!v) {
        snprintf(err, err_len, "out of memory");
        return NULL;
    }
    v->path = strdup(path);
    v->threads = threads;
    v->pkt = av_packet_alloc();
    v->frame = av_frame_alloc();
    v->current_index = -1;
    if (!v->path || !v->pkt || !v->frame) {
        snprintf(err, err_len, "out of memory");
        avf_close(v);
        return NULL;
    }
    if (open_streams(v) < 0) {
        snprintf(err, err_len, "%s", v->err);
        avf_close(v);
        return NULL;
    }
    AVStream *st = v->fmt->streams[v->stream];
    AVRational rate = av_guess_frame_rate(v->fmt, st, NULL);
    v->fps = rate.num > 0 && rate.den > 0 ? av_q2d(rate) : 0.0;
    v->width = v->dec->width;
    v->height = v->dec->height;
    if (v->fps > 0 && st->time_base.num > 0)
        v->frame_dur_tb = (double)st->time_base.den / ((double)st->time_base.num * v->fps);
    v->frame_count = st->nb_frames;
    if (v->frame_count <= 0 && v->fps > 0) {
        double secs = st->duration != AV_NOPTS_VALUE ? st->duration * av_q2d(st->time_base)
                                                     : (double)v->fmt->duration / AV_TIME_BASE;
        v->frame_count = (int64_t)floor(secs * v->fps + 0.5);
    }
    /* Frame 0 fixes the numbering (its time stamp) and proves the stream decodes. */
    int errors = 0;
    int r = decode_next(v, AV_NOPTS_VALUE, &errors);
    if (r < 0 || v->width <= 0 || v->height <= 0 || v->frame_count <= 0) {
        snprintf(err, err_len, "%s", r < 0 ? "its first frame cannot be decoded (damaged file or unknown codec)"
                                           : "the container reports no frames (truncated or damaged file?)");
        avf_close(v);
        return NULL;
    }
    int64_t pts = frame_pts(v->frame);
    v->first_pts = pts != AV_NOPTS_VALUE ? pts : 0;
    v->current_index = 0;
    v->next_index = 1;
    return v;
}

void avf_info(const AvfVideo *v, AvfInfo *out) {
    out->frame_count = v->frame_count;
    out->fps = v->fps;
    out->width = v->width;
    out->height = v->height;
}

/* Frames decoded and container seeks made by the last avf_read. */
void avf_last_read_cost(const AvfVideo *v, int64_t *decoded, int64_t *seeks) {
    *decoded = v->decoded;
    *seeks = v->seeks;
}

/* Positions the demuxer so the next decoded frames lead up to `index`, starting `back` frames
 * before it (0: the keyframe at or before the target). Reopens the file as a last resort. */
static int seek_before(AvfVideo *v, int64_t index, int64_t back) {
    v->seeks++;
    int64_t at = index - back;
    int r = -1;
    if (at > 0) {
        r = av_seek_frame(v->fmt, v->stream, pts_of_index(v, at), AVSEEK_FLAG_BACKWARD);
        if (r >= 0) {
            avcodec_flush_buffers(v->dec);
            v->eof_sent = 0;
            v->drained = 0;
            v->next_index = -1;
            v->current_index = -1;
            return 0;
        }
    }
    /* From the start: reopen, which also clears a decoder stuck after damage. */
    close_streams(v);
    r = open_streams(v);
    return r;
}

/* Whether the held frame has the video's size (0), or an error with v->err set. */
static int check_frame_size(AvfVideo *v) {
    if (v->frame->width != v->width || v->frame->height != v->height) {
        set_err(v, "the frame size changes within the video", 0);
        return AVERROR_INVALIDDATA;
    }
    return 0;
}

/* Converts the held frame with swscale (bicubic, as OpenCV) into `out` as packed `format`,
 * through the cached context *ctx. */
static int sws_to(AvfVideo *v, struct SwsContext **ctx, enum AVPixelFormat format, uint8_t *out, int64_t stride) {
    AVFrame *f = v->frame;
    *ctx = sws_getCachedContext(*ctx, f->width, f->height, (enum AVPixelFormat)f->format, f->width, f->height,
                                format, SWS_BICUBIC, NULL, NULL, NULL);
    if (!*ctx) {
        set_err(v, "cannot convert the frame's pixel format", 0);
        return AVERROR(EINVAL);
    }
    uint8_t *dst[4] = {out, NULL, NULL, NULL};
    int dst_stride[4] = {(int)stride, 0, 0, 0};
    sws_scale(*ctx, (const uint8_t *const *)f->data, f->linesize, 0, f->height, dst, dst_stride);
    return 0;
}

static int convert(AvfVideo *v, uint8_t *out, int64_t stride) {
    int r = check_frame_size(v);
    return r < 0 ? r : sws_to(v, &v->sws, AV_PIX_FMT_BGR24, out, stride);
}

/* Whether the frame's format stores 8-bit luma as its own first plane (YUV 4:2:0/4:2:2/4:4:4,
 * NV12, grey): its bytes are the image's grey levels up to the colour range. */
static int has_luma_plane(enum AVPixelFormat format) {
    const AVPixFmtDescriptor *d = av_pix_fmt_desc_get(format);
    if (!d || (d->flags & (AV_PIX_FMT_FLAG_RGB | AV_PIX_FMT_FLAG_PAL | AV_PIX_FMT_FLAG_BE))) return 0;
    return d->nb_components >= 1 && d->comp[0].plane == 0 && d->comp[0].step == 1 && d->comp[0].offset == 0 &&
           d->comp[0].shift == 0 && d->comp[0].depth == 8;
}

/* Limited-range luma (16-235) to grey 0-255: (y - 16) * 255 / 219 in 8.8 fixed point (298 / 256 =
 * 1.1641), clamped by clamping y to 16-235 first ((235 - 16) * 298 + 128 = 65390 fits 16 bits).
 * The row pointers do not alias, so the compiler vectorises the loop in 16-bit lanes. */
static void expand_luma(const uint8_t *restrict src, uint8_t *restrict dst, int n) {
    for (int x = 0; x < n; x++) {
        uint16_t y = src[x];
        y = y < 16 ? 16 : y > 235 ? 235 : y;
        dst[x] = (uint8_t)((uint16_t)((y - 16) * 298 + 128) >> 8);
    }
}

/* Writes the frame as 8-bit grey (height rows of `stride` bytes): the luma plane, expanded from
 * limited range (16-235) to 0-255 unless the video is full range. That is what converting the
 * BGR frame to grey gives up to rounding (grey = 0.299 R + 0.587 G + 0.114 B of BT.601 RGB is its
 * luma: the chroma terms cancel), at a fraction of the cost: no chroma upsampling, no BGR. */
static int convert_grey(AvfVideo *v, uint8_t *out, int64_t stride) {
    int r = check_frame_size(v);
    if (r < 0) return r;
    AVFrame *f = v->frame;
    enum AVPixelFormat format = (enum AVPixelFormat)f->format;
    if (!has_luma_plane(format)) return sws_to(v, &v->sws_grey, AV_PIX_FMT_GRAY8, out, stride);
    int full = f->color_range == AVCOL_RANGE_JPEG || format == AV_PIX_FMT_YUVJ420P ||
               format == AV_PIX_FMT_YUVJ422P || format == AV_PIX_FMT_YUVJ444P || format == AV_PIX_FMT_GRAY8;
    for (int row = 0; row < f->height; row++) {
        const uint8_t *src = f->data[0] + (int64_t)row * f->linesize[0];
        uint8_t *dst = out + row * stride;
        if (full) {
            memcpy(dst, src, (size_t)f->width);
            continue;
        }
        expand_luma(src, dst, f->width);
    }
    return 0;
}

static int convert_to(AvfVideo *v, uint8_t *out, int64_t stride, int grey) {
    return grey ? convert_grey(v, out, stride) : convert(v, out, stride);
}

/* Decodes frame `index` into `out` (height rows of `stride` bytes, packed BGR, or 8-bit grey when
 * `grey` is set): 0 or a negative code with avf_error set. */
static int read_frame(AvfVideo *v, int64_t index, uint8_t *out, int64_t stride, int fast_seek, int grey) {
    v->decoded = 0;
    v->seeks = 0;
    v->err[0] = 0;
    if (index < 0 || index >= v->frame_count) {
        set_err(v, "past the end", 0);
        return AVERROR(ERANGE);
    }
    if (stride < (int64_t)v->width * (grey ? 1 : 3)) {
        set_err(v, "the output buffer is too small", 0);
        return AVERROR(EINVAL);
    }
    if (index == v->current_index) return convert_to(v, out, stride, grey);
    int errors = 0;
    int64_t back = 0;
    int skip = 1;
    int near = v->next_index >= 0 && index >= v->next_index && index - v->next_index <= AVF_FORWARD_LIMIT;
    /* Near the last frame of a drained decoder: seek again, but decode on from there (playback). */
    int sequential = near && !v->drained;
    if (!sequential) {
        int r = seek_before(v, index, back);
        if (r < 0) return r;
    }
    int64_t target = pts_of_index(v, index);
    int64_t half = (int64_t)(v->frame_dur_tb / 2);
    v->half_frame_tb = half;
    /* Drain early only when scrubbing (two seeks in a row): after a single jump the caller
     * usually plays or steps on, and a drained decoder would have to seek again for that. */
    v->drain_after_pts = !near && fast_seek && v->last_was_seek ? target : AV_NOPTS_VALUE;
    v->last_was_seek = !near;
    for (;;) {
        int r = decode_next(v, skip ? target - half : AV_NOPTS_VALUE, &errors);
        if (r < 0) {
            v->current_index = -1;
            v->next_index = -1;
            if (r == AVERROR_EOF && back < index && v->seeks < 6) {
                /* The stream ended before the frame: it may have been dropped on the way. */
                back = back ? back * 2 : 32;
                skip = 0;
                v->drain_after_pts = AV_NOPTS_VALUE;
                if ((r = seek_before(v, index, back)) < 0) return r;
                continue;
            }
            set_err(v, r == AVERROR_EOF ? "the stream ends before this frame" : "cannot decode this frame", r);
            return r == AVERROR_EOF ? AVERROR_EOF : r;
        }
        int64_t got = v->next_index >= 0 ? v->next_index : -1;
        int64_t at = index_of_frame(v);
        if (frame_pts(v->frame) == AV_NOPTS_VALUE) {
            if (got < 0) {
                /* No time stamps and no count after a seek: count from the start. */
                if ((r = seek_before(v, index, index)) < 0) return r;
                continue;
            }
            at = got;
        }
        v->current_index = at;
        v->next_index = at + 1;
        if (at < index) continue;
        if (at == index) {
            v->drain_after_pts = AV_NOPTS_VALUE;
            return convert_to(v, out, stride, grey);
        }
        /* Landed past the target (the keyframe found lies after it, or the frame was skipped):
         * start further back and decode every frame. */
        if (back >= index || v->seeks >= 6) {
            set_err(v, "the frame cannot be reached by seeking (missing or damaged frames before it)", 0);
            v->current_index = -1;
            v->next_index = -1;
            return AVERROR_INVALIDDATA;
        }
        back = back ? back * 2 : 32;
        if (back > index) back = index;
        skip = 0;
        v->drain_after_pts = AV_NOPTS_VALUE;
        if ((r = seek_before(v, index, back)) < 0) return r;
    }
}

/* Frame `index` as packed BGR (OpenCV's pixels). */
int avf_read(AvfVideo *v, int64_t index, uint8_t *out, int64_t stride, int fast_seek) {
    return read_frame(v, index, out, stride, fast_seek, 0);
}

/* Frame `index` as 8-bit grey (see convert_grey). */
int avf_read_grey(AvfVideo *v, int64_t index, uint8_t *out, int64_t stride, int fast_seek) {
    return read_frame(v, index, out, stride, fast_seek, 1);
}
