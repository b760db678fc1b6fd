/* bin2c - turns a binary file into a C array (build-time host tool). */
#include <stdio.h>

int main(int argc, char **argv)
{
    FILE *f;
    int c;
    unsigned long n = 0;
    if (argc != 3) {
        fprintf(stderr, "usage: bin2c NAME FILE\n");
        return 2;
    }
    f = fopen(argv[2], "rb");
    if (!f) {
        perror(argv[2]);
        return 1;
    }
    printf("/* generated from %s by tools/bin2c; do not edit */\n", argv[2]);
    printf("const unsigned char %s[] = {\n", argv[1]);
    while ((c = fgetc(f)) != EOF) {
        printf("%d,", c);
        if (++n % 32 == 0) putchar('\n');
    }
    printf("};\nconst unsigned long %s_len = %luUL;\n", argv[1], n);
    fclose(f);
    return 0;
}
