/* A renderer's side of tlfr, in C: samples an analytic scene with a thin lens and a shutter
 * and writes them as a v1.3 binary sample buffer (OUT and OUT.header).
 *
 *     cc -O2 -std=c99 -o write_v13 write_v13.c -lm
 *     ./write_v13 scene.bin 128 72 4
 *     tlfr check scene.bin && tlfr reconstruct scene.bin -o scene.exr
 *
 * Camera space: X right, Y down (row 0 is the top of the image), Z = w along the view axis.
 * The scene: a textured plane tilted away to the right behind the plane in focus, and in
 * front of it a striped card that slides to the right over the shutter.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* Camera: vertical field of view across the shorter image side, thin lens. */
static const double FOV_Y = 40.0 * PI / 180.0;
static const double LENS_RADIUS = 0.3;    /* A, camera-space units */
static const double FOCUS_DISTANCE = 5.0; /* F, camera-space units */

/* Background plane Z = 8 + 0.25 X; card at depth 3, half-size 0.5, centre X = -0.6 + 1.2 t. */
static const double WALL_DEPTH = 8.0, WALL_TILT = 0.25;
static const double CARD_DEPTH = 3.0, CARD_HALF = 0.5, CARD_START = -0.6, CARD_TRAVEL = 1.2;

static uint64_t rng_state = 0x9e3779b97f4a7c15ull;

/* A uniform number in [0, 1) (splitmix64). */
static double uniform(void) {
    uint64_t z = (rng_state += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    z ^= z >> 31;
    return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}

/* Shirley-Chiu concentric map of the unit square onto the unit disk: tlfr's (u, v) must be
 * the point on the disk, not the square sample it came from. */
static void square_to_disk(double a, double b, double *u, double *v) {
    double sx = 2.0 * a - 1.0, sy = 2.0 * b - 1.0, r, phi;
    if (sx == 0.0 && sy == 0.0) {
        *u = *v = 0.0;
        return;
    }
    if (fabs(sx) > fabs(sy)) {
        r = sx;
        phi = (PI / 4.0) * (sy / sx);
    } else {
        r = sy;
        phi = PI / 2.0 - (PI / 4.0) * (sx / sy);
    }
    *u = r * cos(phi);
    *v = r * sin(phi);
}

static double checker(double x, double y, double size) {
    return fmod(floor(x / size) + floor(y / size), 2.0) == 0.0 ? 1.0 : 0.0;
}

int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: %s OUT.bin WIDTH HEIGHT SPP\n", argv[0]);
        return 2;
    }
    const char *out_path = argv[1];
    int width = atoi(argv[2]), height = atoi(argv[3]), spp = atoi(argv[4]);
    if (width < 1 || height < 1 || spp < 1) {
        fprintf(stderr, "WIDTH, HEIGHT and SPP must be positive\n");
        return 2;
    }

    /* K: pixels per camera-space unit on the image plane at distance 1 (the focal length in
     * pixels). The circle of confusion of a point at depth w, in pixels per unit of lens
     * coordinate: coc(w) = A K (1/F - 1/w) = C0 / w + C1. */
    double k = (width < height ? width : height) / (2.0 * tan(FOV_Y / 2.0));
    double c1 = LENS_RADIUS * k / FOCUS_DISTANCE;
    double c0 = -LENS_RADIUS * k;
    double cx = 0.5 * width, cy = 0.5 * height;

    char header_path[4096];
    snprintf(header_path, sizeof header_path, "%s.header", out_path);
    FILE *header = fopen(header_path, "w");
    FILE *data = fopen(out_path, "wb");
    if (!header || !data) {
        perror(out_path);
        return 1;
    }
    fprintf(header,
            "Version 1.3\nWidth %d\nHeight %d\nSamples per pixel %d\nMotion model: affine\n"
            "CoC coefficients (coc radius = C0/w+C1): %.17g,%.17g\nEncoding = binary\n"
            "x,y,z/w,w,u,v,t,r,g,b,a,mv_x,mv_y,mv_w,dwdx,dwdy\n",
            width, height, spp, c0, c1);

    /* Samples in pixel order: row, then column, then sample. */
    for (int py = 0; py < height; py++) {
        for (int px = 0; px < width; px++) {
            for (int i = 0; i < spp; i++) {
                float x = (float)(px + uniform()), y = (float)(py + uniform());
                if (x >= (float)(px + 1)) x = nextafterf((float)(px + 1), 0.0f);
                if (y >= (float)(py + 1)) y = nextafterf((float)(py + 1), 0.0f);
                double u, v, t = uniform();
                square_to_disk(uniform(), uniform(), &u, &v);

                /* The ray from lens point A (u, v, 0) through the point of pixel (x, y) on
                 * the plane in focus; D.z = F, so the point at depth z is L + D z / F. */
                double lx = LENS_RADIUS * u, ly = LENS_RADIUS * v;
                double dx = FOCUS_DISTANCE * (x - cx) / k - lx;
                double dy = FOCUS_DISTANCE * (y - cy) / k - ly;
                double dz = FOCUS_DISTANCE;

                double s = CARD_DEPTH / dz;
                double hx = lx + s * dx, hy = ly + s * dy, hz = CARD_DEPTH;
                double card_x = CARD_START + CARD_TRAVEL * t;
                float rec[16];
                memset(rec, 0, sizeof rec);
                if (fabs(hx - card_x) <= CARD_HALF && fabs(hy) <= CARD_HALF) {
                    /* The card: stripes across its own X, so they move with it. */
                    double stripe = checker(hx - card_x + CARD_HALF, 0.0, 0.125);
                    rec[7] = (float)(0.2 + 0.7 * stripe); /* r, g, b: linear radiance */
                    rec[8] = (float)(0.8 - 0.6 * stripe);
                    rec[9] = (float)(0.4 - 0.3 * stripe);
                    /* Motion over the shutter of (x w, y w, w), x = cx + K X / Z at the lens
                     * centre, so (x w) = K X + cx Z: the card moves by CARD_TRAVEL in X. */
                    rec[11] = (float)(k * CARD_TRAVEL);
                    rec[12] = 0.0f;
                    rec[13] = 0.0f;
                    /* dw/dx, dw/dy: the card faces the camera, its depth is constant. */
                } else {
                    /* The wall Z = 8 + 0.25 X: solve lz + s dz = 8 + 0.25 (lx + s dx). */
                    s = (WALL_DEPTH + WALL_TILT * lx) / (dz - WALL_TILT * dx);
                    hx = lx + s * dx;
                    hy = ly + s * dy;
                    hz = s * dz;
                    double square = checker(hx, hy, 0.4);
                    rec[7] = (float)(0.15 + 0.65 * square);
                    rec[8] = (float)(0.2 + 0.5 * square);
                    rec[9] = (float)(0.3 + 0.2 * square);
                    /* Static: no motion. Depth gradient of the plane n.P = d seen through the
                     * lens centre: dw/dx = -w^2 n_x / (K d), with n = (-0.25, 0, 1), d = 8. */
                    rec[14] = (float)(WALL_TILT * hz * hz / (k * WALL_DEPTH));
                    rec[15] = 0.0f;
                }
                rec[0] = x;
                rec[1] = y;
                rec[2] = 0.0f; /* z/w: unused */
                rec[3] = (float)hz;
                rec[4] = (float)u;
                rec[5] = (float)v;
                rec[6] = (float)t;
                rec[10] = 1.0f; /* a: unused */
                /* v1.3 binary is little-endian float32; this assumes a little-endian host. */
                if (fwrite(rec, sizeof rec, 1, data) != 1) {
                    perror(out_path);
                    return 1;
                }
            }
        }
    }
    if (fclose(data) != 0 || fclose(header) != 0) {
        perror(out_path);
        return 1;
    }
    return 0;
}
